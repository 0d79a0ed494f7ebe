"""Speed figures, each as a ratio to something measured beside it in the same run.

    python scripts/bench.py            # one line per figure, the plant step first
    python scripts/bench.py --json     # the same as JSON
    python scripts/bench.py --network  # also the Case 3 loop on the network plant model (trains its stage once)

Absolute times move with the machine and its load; the ratios are what compare across machines. The unit
is the plant step: one period of the buck converter at Ts = 1e-4 (the exact ZOH step with the delayed
output, as every closed loop steps it). It is measured first, and again beside every figure (interleaved
with its repeats, the median), so that each ratio holds on a shared machine whose load moves during the
run: every line ends with the plant step it was measured beside. Then: the `solve_ivp` reference path;
the Case 1 loop; the online Case 3 loop at Ts = 1e-4 on the default (polynomial) offline stage with the
Python step and with the exported C step (`online.backend=python | c`), and the default `run-online`
(`online.backend=auto`), with where a period of the C loop goes; the C step timed inside C and its
footprint; the parts of the Python step and its Jacobians against eager autograd; the offline stage (the
identification data, the network's RLO, a swarm of 20 against one model); a sweep of 64 Case 3
configurations as one compiled batch against running them one by one. The cached offline stage of the
default configuration is used (trained first when absent, about a minute). About a minute on a 2-core
machine.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from tempfile import TemporaryDirectory
from typing import Any

import numpy as np

from narmax_ctrl.closed_loop import TimeGrid, run
from narmax_ctrl.controllers import TSFuzzyIntegral
from narmax_ctrl.plants import BuckConverter
from narmax_ctrl.signals import Sine

TS = 1e-4  # the paper's controller period [s]
SAMPLE_STEPS = 5000  # plant steps of one plant-step sample (about 10 ms)


def plant_step(integrator: str = "zoh", n_steps: int = SAMPLE_STEPS, **kw: Any) -> float:
    """Microseconds per period of the buck converter (Ts = 1e-4) on a 5 Hz sine input, one measurement."""
    plant = BuckConverter(TS, integrator=integrator, **kw)
    steps = (0.4 + 0.3 * np.sin(2 * np.pi * 5 * np.arange(n_steps) * TS)).tolist()
    plant.reset()
    t0 = time.perf_counter()
    for uk in steps:
        plant.step(uk)
    return (time.perf_counter() - t0) / n_steps * 1e6


def _timed(fn: Callable[[], Any]) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


class Report:
    """The figures, each printed as it is measured (or kept for `--json`) with the plant step beside it."""

    def __init__(self, as_json: bool) -> None:
        self.as_json = as_json
        self.res: dict[str, dict[str, Any]] = {}

    def interleaved(self, fns: dict[str, Callable[[], float]], repeats: int) -> tuple[dict[str, list[float]], float]:
        """Each of `fns` once per round, a plant-step sample before every round and after the last: what they
        returned, and the median plant step [us] beside them."""
        out: dict[str, list[float]] = {k: [] for k in fns}
        unit = [plant_step()]
        for _ in range(repeats):
            for k, fn in fns.items():
                out[k].append(fn())
            unit.append(plant_step())
        return out, statistics.median(unit)

    def beside(self, fn: Callable[[], Any]) -> tuple[Any, float]:
        """`fn()` once, between two plant-step samples: its value and their mean [us]."""
        a = plant_step()
        value = fn()
        return value, 0.5 * (a + plant_step())

    def add(self, key: str, label: str, text: str, unit: float, **fields: Any) -> None:
        """One figure: `text` (its ratios), measured beside the plant step `unit` [us]."""
        fields["plant_step_us"] = unit
        if "us_per_step" in fields and key != "plant_step":
            fields["plant_steps"] = fields["us_per_step"] / unit
        self.res[key] = fields
        if not self.as_json:
            print(f"{label + ':':46s} {text}  [plant step {unit:.3g} us]", flush=True)


def steps(us: float, unit: float) -> str:
    """`us` microseconds and as plant steps of `unit` microseconds."""
    return f"{us:.3g} us = {us / unit:.3g} plant steps"


def plant(rep: Report, repeats: int) -> None:
    """The plant step itself (printed first), the nominal model's, and the `solve_ivp` reference path's."""
    samples = [plant_step(n_steps=10_000) for _ in range(2 * repeats + 1)]
    med = statistics.median(samples)
    rep.add("plant_step", "plant step (zoh, delay and uncertainty)", f"{med:.3g} us, {TS * 1e6 / med:.0f}x real "
            f"time at Ts = 1e-4 (spread {max(samples) - min(samples):.2g} us)", med, us_per_step=med,
            spread_us=max(samples) - min(samples), target_us=20.0)  # fmt: skip
    t, unit = rep.interleaved({"nominal": lambda: plant_step(uncertainty=False, delay=False),
                               "ivp": lambda: plant_step("solve_ivp", 100)}, repeats)  # fmt: skip
    nominal, ivp = statistics.median(t["nominal"]), statistics.median(t["ivp"])
    rep.add("plant_zoh_nominal", "plant step, nominal model (1a)", steps(nominal, unit), unit, us_per_step=nominal)
    rep.add("plant_solve_ivp", "plant step, solve_ivp reference", steps(ivp, unit), unit, us_per_step=ivp,
            zoh_speedup=ivp / unit)  # fmt: skip


def loop_us(controller: Any, Ts: float, duration: float) -> float:
    """Microseconds per controller step of the closed loop on the buck converter, the paper's reference."""
    grid = TimeGrid(Ts, TS, duration)
    traj = run(BuckConverter(grid.sim_dt), controller, Sine(), grid, -1.0, 1.0, 500.0)
    return traj.wall_s / round(duration / Ts) * 1e6


def case1(rep: Report, repeats: int) -> None:
    periods = {1e-4: 0.5, 1e-5: 0.1}  # Ts: simulated seconds
    t, unit = rep.interleaved({Ts: lambda Ts=Ts, d=d: loop_us(TSFuzzyIntegral(Ts), Ts, d)
                               for Ts, d in periods.items()}, repeats)  # fmt: skip
    for Ts in periods:
        us = statistics.median(t[Ts])
        rt = Ts * 1e6 / us
        rep.add(f"loop_case1_Ts{Ts:g}", f"Case 1 loop at Ts = {Ts:g}", f"{steps(us, unit)}; {rt:.3g}x real time",
                unit, us_per_step=us, realtime_factor=rt)  # fmt: skip


def compose(overrides: list[str]) -> Any:
    """The run-online configuration with `overrides`, as the library receives it."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_module
    from omegaconf import OmegaConf

    import narmax_ctrl.cli  # noqa: F401  registers the schemas

    with initialize_config_module(version_base="1.3", config_module="narmax_ctrl.conf"):
        return OmegaConf.to_object(hydra_compose("run_online", overrides=overrides))


def online_case3(rep: Report, repeats: int, cache: Path, overrides: tuple[str, ...] = (), tag: str = "") -> Any:
    """The Case 3 loop at Ts = 1e-4 with the Python and the C step and (without `overrides`) the default
    run-online, interleaved; returns the controller (`overrides` of the run_online configuration, `tag` marks
    their keys)."""
    from narmax_ctrl import experiment, export_c

    with TemporaryDirectory() as tmp:
        ctrl = experiment.case3(compose([f"offline.cache_dir={cache}", *overrides]), Path(tmp))
    quiet = ["log.figures=false", "log.tensorboard=false", "log.progress=false"]  # written after the loop anyway
    backends: list[str] = []

    def default_run() -> float:
        with TemporaryDirectory() as tmp:
            m = experiment.run_online(compose([f"offline.cache_dir={cache}", *quiet]), Path(tmp) / "run")
        backends.append(m["backend"])
        return m["wall_s"] / m["steps_completed"] * 1e6

    runs: dict[str, Callable[[], float]] = {"python": lambda: loop_us(ctrl, TS, 0.5)}
    if export_c.compiler() is not None:
        cstep = export_c.CStep(ctrl, "double", build_dir=cache / "c")
        runs["c"] = lambda: loop_us(cstep, TS, 1.0)
    if not tag:
        runs["default"] = default_run
    times, unit = rep.interleaved(runs, repeats)
    med = {k: statistics.median(v) for k, v in times.items()}
    for k, us in med.items():
        rt = TS * 1e6 / us
        extra = f"; {med['python'] / us:.3g}x faster than the Python step" if k != "python" else ""
        key, label = f"loop_case3{tag and '_' + tag}_{k}", f"Case 3 loop{tag and f' ({tag})'}, online.backend={k}"
        if k == "default":
            key, label = "run_online_default", "run-online, the default (online.backend=auto)"
            extra += f" (it ran the {backends[0]} step)"
        rep.add(key, label, f"{steps(us, unit)}; {rt:.3g}x real time{extra}", unit, us_per_step=us,
                realtime_factor=rt, spread_us=max(times[k]) - min(times[k]), target_us=100.0,
                **({"backend": backends[0]} if k == "default" else {}))  # fmt: skip
        if k == "c":
            breakdown(rep, cstep, us, unit)
    return ctrl


def breakdown(rep: Report, cstep: Any, loop: float, unit: float) -> None:
    """Where a period of the loop with the C step goes: the plant step, the C step called through ctypes,
    its signals copied into the record, and the rest (the loop's observation, saturation and recording)."""
    from narmax_ctrl.controllers import Observation

    n = 20_000
    obs = Observation(0, 0.0, 1.0, 1.0, 0.5, (0.0, 0.0), 0.0)
    row = np.zeros(len(cstep.signal_names))
    cstep.reset()

    def record() -> None:
        row[:] = cstep.signals()

    call = _timed(lambda: [cstep.step(obs) for _ in range(n)]) / n * 1e6
    sig = _timed(lambda: [record() for _ in range(n)]) / n * 1e6
    rest = loop - unit - call - sig
    rep.add("loop_case3_c_parts", "  its period: plant, C step, signals, rest",
            f"1 + {call / unit:.3g} + {sig / unit:.3g} + {rest / unit:.3g} plant steps ({unit:.3g} + {call:.3g} + "
            f"{sig:.3g} + {rest:.3g} us)", unit, c_step_call_us=call, signals_us=sig, rest_us=rest)  # fmt: skip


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


def c_step(rep: Report, ctrl: Any, repeats: int) -> None:
    """The exported C step timed in C (no Python in the loop) and its footprint."""
    from narmax_ctrl import export_c

    cc = export_c.compiler()
    if cc is None:
        rep.add("c_step", "C step", "skipped: no C compiler", plant_step(), skipped=True)
        return
    with TemporaryDirectory() as tmp:
        exes, state = {}, {}
        for dtype in ("double", "float"):
            folder = Path(tmp) / dtype
            export_c.write(ctrl, folder, dtype)
            (folder / "bench.c").write_text(C_HARNESS)
            exes[dtype] = folder / "bench"
            subprocess.run([cc, *export_c.CFLAGS, str(folder / "bench.c"), str(folder / "narmax_ctrl.c"), "-o",
                            str(exes[dtype]), "-lm"], check=True)  # fmt: skip
            state[dtype] = export_c.CStep(ctrl, dtype, build_dir=folder / "lib").state_bytes

        def timed_in_c(exe: Path) -> float:
            return float(subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split()[0])

        times, unit = rep.interleaved({k: lambda exe=exe: timed_in_c(exe) for k, exe in exes.items()}, repeats)
    for dtype, t in times.items():
        us = statistics.median(t)
        const = (ctrl.P.theta.size + ctrl.C.theta.size) * (8 if dtype == "double" else 4)
        rep.add(f"c_step_{dtype}", f"C step ({dtype}), timed in C", f"{steps(us, unit)}; state {state[dtype]:,} "
                f"bytes, weights {const:,} bytes", unit, us_per_step=us, spread_us=max(t) - min(t), target_us=5.0,
                state_bytes=state[dtype], constant_bytes=const)  # fmt: skip


def parts(rep: Report, ctrl: Any) -> None:
    """The parts of the Python step called alone, and the closed-form Jacobians against eager autograd."""
    import torch

    P, C = ctrl.P, ctrl.C
    x, d = ctrl.x_prev.copy(), ctrl.d_prev.copy()
    calls = {"model grads": lambda: P.grads(x), "model forward": lambda: P(x),
             "model value and gain": lambda: P.value_and_gain(x, 0), "controller grads": lambda: C.grads(d),
             "controller forward": lambda: C(d), "controller project": C.project}  # fmt: skip
    n = 20_000
    for name, fn in calls.items():
        us, unit = rep.beside(lambda fn=fn: _timed(lambda: [fn() for _ in range(n)]) / n * 1e6)
        rep.add(f"part_{name.replace(' ', '_')}", f"  Python step part: {name}", steps(us, unit), unit,
                us_per_step=us)  # fmt: skip
    model, fz, m = ctrl.model0.double(), ctrl.ctrl0.double(), 2000
    for name, module, arg, closed in (("model", model, x, calls["model grads"]),
                                      ("controller", fz, d, calls["controller grads"])):  # fmt: skip
        params = list(module.parameters())

        def auto(module=module, arg=arg, params=params) -> None:
            xt = torch.tensor(arg, requires_grad=True)
            torch.autograd.grad(module(xt), [xt, *params])

        (us, auto_us), unit = rep.beside(
            lambda closed=closed, auto=auto: [_timed(lambda fn=fn: [fn() for _ in range(m)]) / m * 1e6
                                              for fn in (closed, auto)])  # fmt: skip
        rep.add(f"jacobian_{name}", f"  {name} Jacobians, closed form", f"{steps(us, unit)}; {auto_us / us:.0f}x "
                f"faster than eager autograd ({auto_us:.3g} us)", unit, us_per_step=us, autograd_us=auto_us,
                speedup_vs_autograd=auto_us / us)  # fmt: skip


def offline_rlo(rep: Report, repeats: int) -> None:
    """The identification data; the default RLO of the network plant model; a swarm of 20 against one model
    for the same Adam epochs."""
    import dataclasses

    import torch
    from hydra import compose as hydra_compose
    from hydra import initialize_config_module
    from omegaconf import OmegaConf

    from narmax_ctrl import build, offline, rlo
    from narmax_ctrl.offline.cache import objects

    with initialize_config_module(version_base="1.3", config_module="narmax_ctrl.conf"):
        cfg = OmegaConf.to_object(hydra_compose("train_offline", overrides=["offline.model.kind=network"]))
    plant_, reference, settings = objects(cfg)
    rng = np.random.default_rng(cfg.seed)
    (d, data_s), unit = rep.beside(lambda: _value_and_time(
        lambda: offline.identification_data(plant_, reference, settings, rng)))  # fmt: skip
    n = cfg.offline.excitation.n_samples
    per = data_s / n * 1e6
    rep.add("offline_data", "offline: identification data", f"{data_s:.3g} s for {n:,} samples, {steps(per, unit)} "
            "per sample", unit, seconds=data_s, us_per_step=per)  # fmt: skip
    problem = offline.narx_problem(settings, d)
    s = build.rlo_settings(cfg.offline.model.rlo, cfg.seed, "offline.model.rlo")
    torch.set_num_threads(1)
    fit, unit = rep.beside(lambda: rlo.train(problem, s).fit_s)
    rep.add("rlo_default_network", "offline: default RLO, network model", f"{fit:.3g} s = "
            f"{fit / unit:.3g} million plant steps ({s.particles} particles x {s.iterations} iterations + the final "
            "L-BFGS)", unit, seconds=fit, plant_steps=fit * 1e6 / unit, target_s=30.0)  # fmt: skip
    epochs = 10
    swarm = dataclasses.replace(s, iterations=1, epochs=epochs, final_epochs=0, mode="multistart")
    one = dataclasses.replace(swarm, particles=1)
    t, unit = rep.interleaved({"swarm": lambda: rlo.train(problem, swarm).fit_s,
                               "one": lambda: rlo.train(problem, one).fit_s}, repeats)  # fmt: skip
    ts, to = statistics.median(t["swarm"]), statistics.median(t["one"])
    rep.add("swarm20_vs_single", "offline: a swarm of 20 against one model", f"{ts / to:.3g}x one model "
            f"({ts:.3g} s against {to:.3g} s, {epochs} epochs)", unit, ratio=ts / to, swarm_s=ts, single_s=to,
            target_ratio=3.0)  # fmt: skip


def _value_and_time(fn: Callable[[], Any]) -> tuple[Any, float]:
    t0 = time.perf_counter()
    value = fn()
    return value, time.perf_counter() - t0


def batched_sweep(rep: Report, cache: Path, n_single: int = 3) -> None:
    """64 Case 3 configurations (alpha_X x leak x Ki_X, 1 s each) as one compiled batch, against running them one
    by one (each a default run-online, and with online.backend=python)."""
    import itertools

    from narmax_ctrl import batch, export_c
    from narmax_ctrl.experiment import run_online

    if export_c.compiler() is None:
        rep.add("batched_sweep_64", "batched sweep", "skipped: no C compiler", plant_step(), skipped=True)
        return
    grid = list(itertools.product([0.1, 0.2, 0.3, 0.6], [3e-4, 1e-3, 3e-3, 1e-2], [17.5, 25.0, 35.0, 50.0]))
    quiet = ["log.tensorboard=false", "log.figures=false", "log.progress=false"]

    def configs(*extra: str) -> list[Any]:
        return [compose([f"case.alpha_X={a}", f"case.leak={b}", f"case.Ki_X={k}", f"offline.cache_dir={cache}", *quiet,
                         *extra]) for a, b, k in grid]  # fmt: skip

    cfgs, python = configs(), configs("online.backend=python")[:n_single]
    loops: list[float] = []
    singles: dict[str, list[dict[str, Any]]] = {"default": [], "python": []}

    def batched() -> float:
        t0 = time.perf_counter()
        loops.append(batch.run_batch(cfgs, cache / "c")[1])
        return time.perf_counter() - t0

    def one_by_one(which: str, cs: list[Any]) -> float:
        with TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            singles[which].extend(run_online(c, Path(tmp) / str(i)) for i, c in enumerate(cs))
            return (time.perf_counter() - t0) / len(cs)

    t, unit = rep.interleaved({"batch": batched, "default": lambda: one_by_one("default", cfgs[:n_single]),
                               "python": lambda: one_by_one("python", python)}, 2)  # fmt: skip
    loop_s, total_s = statistics.median(loops), statistics.median(t["batch"])
    n = len(cfgs)
    us = loop_s / (n * 1e4) * 1e6
    fields: dict[str, Any] = {"us_per_step": us, "configs": n, "batch_loop_s": loop_s, "batch_total_s": total_s,
                              "aggregate_realtime_factor": n / total_s, "aggregate_realtime_factor_loop": n / loop_s,
                              "target_realtime": 20.0, "target_speedup": 5.0}  # fmt: skip
    than = []
    for which in ("default", "python"):
        one_s, one_loop_s = statistics.median(t[which]), statistics.median(m["wall_s"] for m in singles[which])
        backend = singles[which][0]["backend"]
        fields |= {f"one_by_one_{which}_backend": backend, f"one_by_one_{which}_s_per_config": one_s,
                   f"speedup_vs_one_by_one_{which}": n * one_s / total_s,
                   f"speedup_vs_one_by_one_{which}_loops": n * one_loop_s / loop_s}  # fmt: skip
        than.append(f"{n * one_s / total_s:.3g}x faster than one by one with the {backend} step (loops "
                    f"{n * one_loop_s / loop_s:.3g}x)")  # fmt: skip
    rep.add("batched_sweep_64", "batched sweep, 64 configurations x 1 s",
            f"{steps(us, unit)} per configuration-step; {n / total_s:.3g}x real time aggregate (loop alone "
            f"{n / loop_s:.3g}x); {'; '.join(than)}", unit, **fields)  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", action="store_true", help="print JSON instead of lines")
    ap.add_argument("--repeats", type=int, default=3, help="repeats of each timing (the median is reported)")
    ap.add_argument("--cache-dir", type=Path, default=Path("outputs/cache"), help="the offline stages' cache")
    ap.add_argument("--network", action="store_true", help="also the Case 3 loop on the network plant model")
    args = ap.parse_args()
    rep, cache, t0 = Report(args.json), args.cache_dir.resolve(), time.perf_counter()

    plant(rep, args.repeats)
    case1(rep, args.repeats)
    ctrl = online_case3(rep, args.repeats, cache)
    c_step(rep, ctrl, args.repeats)
    parts(rep, ctrl)
    if args.network:
        online_case3(rep, args.repeats, cache, ("offline.model.kind=network",), "network")
    offline_rlo(rep, args.repeats)
    batched_sweep(rep, cache)
    wall = time.perf_counter() - t0
    if args.json:
        print(json.dumps({"plant_step_us": rep.res["plant_step"]["us_per_step"], **rep.res, "bench_s": wall},
                         indent=2, allow_nan=False))  # fmt: skip
    else:
        print(f"{'bench:':46s} {wall:.0f} s in all")


if __name__ == "__main__":
    main()
