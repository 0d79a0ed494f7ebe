"""Range checks of the case: its period, and the Case 3 values that depend on the run."""

from __future__ import annotations

from typing import Any

from .rules import owns, require

#: case.jump_hold in periods: the C step counts them in a long (32 bits on a MCU)
MAX_HOLD_PERIODS = 2**31 - 1


@owns("case.Ts")
def check_case_period(case: Any) -> None:
    """A case's own period (null: the plant's, `nodes.controller_period`); a plug-in's too."""
    Ts = getattr(case, "Ts", None)
    require(Ts is None or Ts > 0, "case.Ts", "> 0 (or null for plant.Ts)", Ts)


@owns("case.jump_hold", "case.soft_start")
def check_case3(case: Any, Ts: float, duration: float | None) -> None:
    """Case 3's values that depend on its period `Ts` and on the run's `duration` (None: no loop runs, export-c);
    the others are `Case3Settings`' business (`build.case3_settings`)."""
    if case.jump_hold is not None:  # null: the echo's longest delay (`Case3Settings.with_echo_delay`)
        require(case.jump_hold / Ts <= MAX_HOLD_PERIODS, "case.jump_hold",
                f"at most {MAX_HOLD_PERIODS:,} periods of {Ts:g} s (the C step's counter)", case.jump_hold)  # fmt: skip
    if duration is not None:
        require(case.soft_start < duration, "case.soft_start",
                f"< duration = {duration:g} s (the target would not reach a jump of the reference within the run; "
                "0 turns the soft start off)", case.soft_start)  # fmt: skip
