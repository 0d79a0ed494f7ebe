"""Speed figures, measured side by side in one run (this machine is shared: compare ratios).

    python scripts/bench.py            # table
    python scripts/bench.py --json     # the same as JSON

Sections: the plant's step (zoh against the solve_ivp reference); the
closed loop's real-time factor (simulated seconds per wall second of the loop
alone) for Case 1; the offline stage: the default RLO of the plant model, and
a swarm of 20 against one model for the same epochs (the batched swarm's
cost ratio); the online Case 3 loop at Ts = 1e-4 with the plant, and the
parts of its step called alone (the cached offline stage of the default
configuration is used, trained first when absent); the exported C step,
timed inside C, its footprint, and the Python loop driving it; a sweep of 64
Case 3 configurations as one compiled batch against running them one by one.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np

from narmax_ctrl.closed_loop import TimeGrid, run
from narmax_ctrl.controllers import TSFuzzyIntegral
from narmax_ctrl.plants import BuckConverter
from narmax_ctrl.signals import Sine


def _repeat(fn, repeats: int) -> tuple[float, float]:
    """Median and spread (max - min) of `fn()` over repeats, in seconds."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), max(times) - min(times)


def plant_step(integrator: str, n_steps: int, repeats: int, **kw) -> dict[str, float]:
    plant = BuckConverter(1e-4, integrator=integrator, **kw)
    u = 0.4 + 0.3 * np.sin(2 * np.pi * 5 * np.arange(n_steps) * 1e-4)
    steps = u.tolist()

    def go() -> None:
        plant.reset()
        for uk in steps:
            plant.step(uk)

    med, spread = _repeat(go, repeats)
    return {"us_per_step": med / n_steps * 1e6, "spread_us": spread / n_steps * 1e6}


def case1_loop(Ts: float, duration: float, repeats: int) -> dict[str, float]:
    grid = TimeGrid(Ts, 1e-4, duration)
    plant = BuckConverter(grid.sim_dt)
    ctrl = TSFuzzyIntegral(Ts)
    walls = [run(plant, ctrl, Sine(), grid, -1.0, 1.0, 500.0).wall_s for _ in range(repeats)]
    med = statistics.median(walls)
    return {"realtime_factor": duration / med, "us_per_step": med / round(duration / Ts) * 1e6,
            "spread_s": max(walls) - min(walls)}  # fmt: skip


def offline_rlo(repeats: int) -> dict[str, dict[str, float]]:
    """Default RLO of the network plant model (`model.kind=network`) on the default data; swarm of 20 vs one
    model, same Adam epochs."""
    import dataclasses

    import torch
    from hydra import compose, initialize_config_module
    from omegaconf import OmegaConf

    import narmax_ctrl.cli  # noqa: F401  registers the schemas
    from narmax_ctrl import build, offline, rlo
    from narmax_ctrl.offline.cache import objects

    with initialize_config_module(version_base="1.3", config_module="narmax_ctrl.conf"):
        cfg = OmegaConf.to_object(compose("train_offline", overrides=["model.kind=network"]))
    plant, reference, settings = objects(cfg)
    t0 = time.perf_counter()
    d = offline.identification_data(plant, reference, settings, np.random.default_rng(cfg.seed))
    data_s = time.perf_counter() - t0
    problem = offline.narx_problem(settings, d)
    s = build.rlo_settings(cfg.model.rlo, cfg.seed, "model.rlo")
    torch.set_num_threads(1)
    default = [rlo.train(problem, s).fit_s for _ in range(max(1, repeats // 2))]
    epochs = 10
    swarm = dataclasses.replace(s, iterations=1, epochs=epochs, final_epochs=0, mode="multistart")
    one = dataclasses.replace(swarm, particles=1)
    swarm_t = [rlo.train(problem, swarm).fit_s for _ in range(repeats)]
    one_t = [rlo.train(problem, one).fit_s for _ in range(repeats)]
    t_swarm, t_one = statistics.median(swarm_t), statistics.median(one_t)
    return {
        "offline_data_s": {"us_per_step": data_s / cfg.excitation.n_samples * 1e6, "seconds": data_s},
        "rlo_default_model": {"seconds": statistics.median(default), "spread_s": max(default) - min(default),
                              "particles": s.particles, "iterations": s.iterations, "target_s": 30.0},
        "swarm20_vs_single": {"swarm_s": t_swarm, "single_s": t_one, "spread_s": max(swarm_t) - min(swarm_t),
                              "ratio": t_swarm / t_one, "epochs": epochs, "target_ratio": 3.0},
    }  # fmt: skip


def jacobians_vs_autograd(ctrl, x: np.ndarray, d: np.ndarray, n: int = 2000) -> dict[str, dict[str, float]]:
    """One output and its gradients (input and parameters): the closed-form kernels against eager autograd."""
    import torch

    model, fz = ctrl.model0.double(), ctrl.ctrl0.double()
    out = {}
    for name, module, arg, closed in (("model", model, x, lambda: ctrl.P.grads(x)),
                                      ("controller", fz, d, lambda: ctrl.C.grads(d))):  # fmt: skip
        params = list(module.parameters())

        def auto(module=module, arg=arg, params=params) -> None:
            xt = torch.tensor(arg, requires_grad=True)
            torch.autograd.grad(module(xt), [xt, *params])

        t = []
        for fn in (closed, auto):
            t0 = time.perf_counter()
            for _ in range(n):
                fn()
            t.append((time.perf_counter() - t0) / n * 1e6)
        out[f"jacobian_{name}"] = {"us_per_step": t[0], "autograd_us": t[1], "speedup_vs_autograd": t[1] / t[0]}
    return out


def online_case3(repeats: int, overrides: tuple[str, ...] = (), tag: str = "case3") -> dict[str, dict[str, float]]:
    """The Case 3 loop at Ts = 1e-4 (plant included), and its parts called alone (`overrides`: of the
    run_online configuration, e.g. the polynomial plant model; `tag` prefixes the keys)."""
    from tempfile import TemporaryDirectory

    from hydra import compose, initialize_config_module
    from omegaconf import OmegaConf

    import narmax_ctrl.cli  # noqa: F401  registers the schemas
    from narmax_ctrl import experiment

    with TemporaryDirectory() as tmp, initialize_config_module(version_base="1.3", config_module="narmax_ctrl.conf"):
        cfg = OmegaConf.to_object(
            compose("run_online", overrides=[f"cache_dir={Path.cwd() / 'outputs' / 'cache'}", *overrides])
        )
        ctrl = experiment.case3(cfg, 1e-4, Path(tmp))
    plant = BuckConverter(1e-4)
    grid = TimeGrid(1e-4, 1e-4, 1.0)
    walls = [run(plant, ctrl, Sine(), grid, -1.0, 1.0, 500.0).wall_s for _ in range(repeats)]
    med = statistics.median(walls)
    out = {f"loop_{tag}_Ts1e-4": {"us_per_step": med / 1e4 * 1e6, "spread_us": (max(walls) - min(walls)) / 1e4 * 1e6,
                                 "realtime_factor": 1.0 / med, "target_us": 100.0}}  # fmt: skip
    out |= {f"{tag}_{k}" if tag != "case3" else k: v for k, v in c_step(ctrl).items()}
    P, C = ctrl.P, ctrl.C
    x, d = ctrl.x_prev.copy(), ctrl.d_prev.copy()
    if tag == "case3":
        out |= jacobians_vs_autograd(ctrl, x, d)
    parts = {
        "model_grads": lambda: P.grads(x),
        "model_forward": lambda: P(x),
        "model_value_and_gain": lambda: P.value_and_gain(x, 0),
        "controller_grads": lambda: C.grads(d),
        "controller_forward": lambda: C(d),
        "controller_project": C.project,
        "plant_step": lambda: plant.step(0.3),
    }
    for name, fn in parts.items():
        n = 20_000
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        out[f"{tag}_part_{name}"] = {"us_per_step": (time.perf_counter() - t0) / n * 1e6}
    return out


C_HARNESS = """#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <time.h>
#include "narmax_ctrl.h"
int main(void) {
    static narmax_ctrl_state s;
    struct timespec a, b;
    const long n = 200000;
    real y = 0, acc = 0;
    narmax_ctrl_init(&s);
    clock_gettime(CLOCK_MONOTONIC, &a);
    for (long k = 0; k < n; k++) {
        real r = (real)(12.0 * sin(30.0 * (k + 1) * 1e-4));
        real u = narmax_ctrl_step(&s, r, y);
        y = (real)(0.9 * y + 0.1 * 26.0 * u);  /* a first-order stand-in for the plant */
        acc += u;
    }
    clock_gettime(CLOCK_MONOTONIC, &b);
    printf("%.6f %g\\n", ((b.tv_sec - a.tv_sec) * 1e9 + (b.tv_nsec - a.tv_nsec)) / n / 1e3, (double)acc);
    return 0;
}
"""


def c_step(ctrl) -> dict[str, dict[str, float]]:  # ctrl: an AdaptivePredictive
    """The exported C step timed in C (no Python in the loop), its footprint, and the Python loop driving it."""
    import subprocess
    from tempfile import TemporaryDirectory

    from narmax_ctrl import export_c

    out: dict[str, dict[str, float]] = {}
    cc = export_c.compiler()
    if cc is None:
        return {"c_step": {"skipped_no_compiler": 1.0}}
    for dtype in ("double", "float"):
        with TemporaryDirectory() as tmp:
            folder = Path(tmp)
            export_c.write(ctrl, folder, dtype)
            (folder / "bench.c").write_text(C_HARNESS)
            exe = folder / "bench"
            subprocess.run([cc, *export_c.CFLAGS, str(folder / "bench.c"), str(folder / "narmax_ctrl.c"), "-o",
                            str(exe), "-lm"], check=True)  # fmt: skip
            times = [float(subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split()[0])
                     for _ in range(3)]  # fmt: skip
            cs = export_c.CStep(ctrl, dtype, build_dir=folder / "lib")
            size = 8 if dtype == "double" else 4
            out[f"c_step_{dtype}"] = {"us_per_step": statistics.median(times), "spread_us": max(times) - min(times),
                                      "target_us": 5.0,
                                      "state_bytes": cs.state_bytes,
                                      "constant_bytes": (ctrl.P.theta.size + ctrl.C.theta.size) * size}  # fmt: skip
            if dtype == "double":
                grid = TimeGrid(1e-4, 1e-4, 1.0)
                wall = statistics.median(run(BuckConverter(1e-4), cs, Sine(), grid, -1.0, 1.0, 500.0).wall_s
                                         for _ in range(3))  # fmt: skip
                out["loop_case3_backend_c"] = {"us_per_step": wall / 1e4 * 1e6, "realtime_factor": 1.0 / wall}
    return out


def batched_sweep(n_single: int = 3) -> dict[str, dict[str, float]]:
    """64 Case 3 configurations (alpha_X x leak x Ki_X, 1 s each) as one compiled batch, against one by one."""
    import itertools
    from tempfile import TemporaryDirectory

    from hydra import compose, initialize_config_module
    from omegaconf import OmegaConf

    import narmax_ctrl.cli  # noqa: F401  registers the schemas
    from narmax_ctrl import batch, export_c
    from narmax_ctrl.experiment import run_online

    if export_c.compiler() is None:
        return {"batched_sweep_64": {"skipped_no_compiler": 1.0}}
    cache = Path.cwd() / "outputs" / "cache"
    grid = itertools.product([0.1, 0.2, 0.3, 0.6], [3e-4, 1e-3, 3e-3, 1e-2], [17.5, 25.0, 35.0, 50.0])
    with initialize_config_module(version_base="1.3", config_module="narmax_ctrl.conf"):
        cfgs = [OmegaConf.to_object(compose("run_online", overrides=[
            f"case.alpha_X={a}", f"case.leak={b}", f"case.Ki_X={k}", f"cache_dir={cache}", "log.tensorboard=false",
            "log.figures=false"])) for a, b, k in grid]  # fmt: skip
    with TemporaryDirectory() as tmp:
        loops, totals = [], []
        for _ in range(2):
            t0 = time.perf_counter()
            loops.append(batch.run_batch(cfgs, cache / "c")[1])
            totals.append(time.perf_counter() - t0)
        loop_s, total_s = statistics.median(loops), statistics.median(totals)
        t0 = time.perf_counter()
        singles = [run_online(c, Path(tmp) / str(i)) for i, c in enumerate(cfgs[:n_single])]
        one_s = (time.perf_counter() - t0) / n_single
    one_loop_s = statistics.median(m["wall_s"] for m in singles)
    n = len(cfgs)
    return {"batched_sweep_64": {
        "configs": n, "batch_loop_s": loop_s, "batch_total_s": total_s, "spread_s": max(totals) - min(totals),
        "aggregate_realtime_factor": n / total_s, "aggregate_realtime_factor_loop": n / loop_s,
        "one_by_one_s_per_config": one_s, "speedup_vs_one_by_one": n * one_s / total_s,
        "speedup_vs_one_by_one_loops": n * one_loop_s / loop_s, "target_realtime": 20.0, "target_speedup": 5.0,
    }}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", action="store_true", help="print JSON instead of a table")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()

    res: dict[str, dict[str, float]] = {
        "plant_zoh_full": plant_step("zoh", 10_000, args.repeats),
        "plant_zoh_nominal": plant_step("zoh", 10_000, args.repeats, uncertainty=False, delay=False),
        "plant_solve_ivp_full": plant_step("solve_ivp", 200, max(1, args.repeats // 2)),
        "loop_case1_Ts1e-4": case1_loop(1e-4, 1.0, args.repeats),
        "loop_case1_Ts1e-5": case1_loop(1e-5, 0.2, args.repeats),
    }
    res |= offline_rlo(args.repeats)
    res |= online_case3(args.repeats)  # the default stage: the polynomial model
    res |= online_case3(args.repeats, ("model.kind=network",), "case3_network")
    res |= batched_sweep()
    ref = res["plant_solve_ivp_full"]["us_per_step"]
    for key in ("plant_zoh_full", "plant_zoh_nominal"):
        res[key]["speedup_vs_solve_ivp"] = ref / res[key]["us_per_step"]
    res["plant_zoh_full"]["target_us"] = 20.0
    if args.json:
        print(json.dumps(res, indent=2, allow_nan=False))
        return
    print(f"{'section':32s} {'us/step':>10s} {'spread':>9s}  other")
    for key, r in res.items():
        spread = r.get("spread_us", float("nan"))
        other = ", ".join(f"{k} {v:.4g}" for k, v in r.items() if k not in ("us_per_step", "spread_us"))
        print(f"{key:32s} {r.get('us_per_step', float('nan')):10.2f} {spread:9.2f}  {other}")


if __name__ == "__main__":
    main()
