"""`import narmax_ctrl` and a refused configuration load none of the heavy libraries; the exported names resolve."""

import json
import subprocess
import sys

import narmax_ctrl

HEAVY = ("torch", "numba", "matplotlib", "tensorboard")

#: in a fresh interpreter: the package, the configuration, and three refusals through the console entry points
#: (a range check of each command, a key the schema does not have); what each exits with, what got imported
CHECK = """
import json, os, sys
import narmax_ctrl, narmax_ctrl.config
from narmax_ctrl import cli, plants

out = {"exports": narmax_ctrl.BuckConverter is plants.BuckConverter
       and narmax_ctrl.Case3Settings.__module__ == "narmax_ctrl.online.settings"
       and set(narmax_ctrl.__all__) <= set(dir(narmax_ctrl)), "codes": []}
for argv in (["run-online", "plant.Ts=-1"], ["train-offline", "offline.excitation.n_samples=-5"],
             ["run-online", "case.nosuchkey=1"]):
    sys.argv = [*argv, "hydra.run.dir=run"]
    os.environ.pop("HYDRA_FULL_ERROR", None)  # each run as from a shell (the entry point sets it)
    main = cli.run_online_main if argv[0] == "run-online" else cli.train_offline_main
    try:
        main()
    except SystemExit as exc:
        out["codes"].append(exc.code)
out["heavy"] = sorted(m for m in HEAVY if m in sys.modules)
print(json.dumps(out))
"""


def test_a_refused_configuration_imports_nothing_heavy(tmp_path):
    code = f"HEAVY = {HEAVY!r}\n{CHECK}"
    p = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stdout + p.stderr
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert out == {"exports": True, "codes": [2, 2, 2], "heavy": []}, p.stdout + p.stderr
    for line in ("plant.Ts must be > 0", "excitation.n_samples must be >= 100", "Key 'nosuchkey' not in"):
        assert line in p.stdout + p.stderr, p.stdout + p.stderr


def test_every_exported_name_resolves():
    from narmax_ctrl import closed_loop, offline, plants

    assert set(narmax_ctrl.__all__) == set(narmax_ctrl._EXPORTS) | {"__version__"}
    for name in narmax_ctrl.__all__:
        assert getattr(narmax_ctrl, name) is not None, name
    assert narmax_ctrl.BuckConverter is plants.BuckConverter
    assert narmax_ctrl.run_closed_loop is closed_loop.simulate
    assert narmax_ctrl.train_offline is offline.stage.train
    assert narmax_ctrl.plants is plants  # a submodule, as an eager import would have it
