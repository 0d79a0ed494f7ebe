"""Peer comparison with the echo: SysIdentPy's FROLS given what the default model is given.

On each seed's identification records of the full buck converter (the default `train-offline` data and
split), FROLS (degree 2, `ylag` 8, `xlag` 4, AIC among 30, the input shifted one sample so that its
`x(k-1)` is the `u_k` the converter answers) is fitted to the undelayed output of the training part
(`offline.identification.undelayed`: the plant's delay schedule, the package's `zeta` estimate); its
free run over the test part, the echo added back (`Echo.outputs`), is scored as the package scores its
own. Needs SysIdentPy beside the package (the `peer` extra, in its own environment):

    python scripts/peer_sysidentpy_echo.py [--seeds 0 1 2 3 4]
"""

from __future__ import annotations

import argparse
import json
import logging
import statistics

import numpy as np
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf
from sysidentpy.basis_function import Polynomial
from sysidentpy.model_structure_selection import FROLS
from sysidentpy.parameter_estimation import LeastSquares

import narmax_ctrl.cli  # noqa: F401  registers the schemas
from narmax_ctrl import offline, validation
from narmax_ctrl.offline.cache import objects
from narmax_ctrl.offline.identification import undelayed

YLAG, XLAG, DEGREE, N_INFO = 8, 4, 2, 30


def frols_with_echo(seed: int) -> dict[str, float]:
    """FROLS on one seed's undelayed output; the test part's free-run NRMSE on the output and `zeta`."""
    with initialize_config_module(version_base="1.3", config_module="narmax_ctrl.conf"):
        cfg = OmegaConf.to_object(compose("train_offline", overrides=[f"seed={seed}"]))
    plant, reference, s = objects(cfg)
    d = undelayed(offline.identification_data(plant, reference, s, np.random.default_rng(seed)), plant, s)
    y, w, u = d.measured(), d.y, np.r_[d.u[1:], d.u[-1]]
    train, test = d.k[d.parts["train"]], d.k[d.parts["test"]]
    m = max(YLAG, XLAG)
    model = FROLS(order_selection=True, info_criteria="aic", n_info_values=N_INFO, ylag=YLAG, xlag=XLAG,
                  estimator=LeastSquares(), basis_function=Polynomial(degree=DEGREE))  # fmt: skip
    a, b = int(train[0]) - m, int(train[-1]) + 1
    model.fit(X=u[a:b, None], y=w[a:b, None])
    a = int(test[0]) - m
    free_w = model.predict(X=u[a:, None], y=w[a:, None], steps_ahead=None).ravel()[m:]
    rows = np.arange(int(test[0]), len(y))
    if not np.all(np.isfinite(free_w)):
        return {"zeta": d.echo.zeta, "free_run_nrmse": float("inf")}
    y_hat = d.echo.outputs(free_w, y, d.t, rows, free=True)
    return {"zeta": d.echo.zeta, "free_run_nrmse": validation.nrmse(y[rows], y_hat)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    a = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    rows = {seed: frols_with_echo(seed) for seed in a.seeds}
    print(json.dumps(rows, indent=2))
    print("median free-run NRMSE", statistics.median(r["free_run_nrmse"] for r in rows.values()))


if __name__ == "__main__":
    main()
