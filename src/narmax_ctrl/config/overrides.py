"""The command line's side of the configuration: a composition error as one line, whether an override's key is
in the schema, and which overrides set a key the command will not read."""

from __future__ import annotations

from dataclasses import fields, is_dataclass

from hydra.errors import OverrideParseException
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException


def composition_message(exc: BaseException) -> str:
    """A Hydra or OmegaConf composition error as one line: the key, what is wrong, what is available."""
    lines = [ln for ln in str(exc).splitlines() if ln.strip() and not ln.startswith("See https")]
    if isinstance(exc, OverrideParseException) and lines and not lines[0].startswith("Error parsing override"):
        reason = lines[0]  # the grammar's own words, which name no override
        if reason.startswith("LexerNoViableAltException") and len(lines) > 1 and "^" in lines[1]:
            at = lines[1].index("^")
            reason = f"the character {lines[0][at]!r} is not allowed unquoted" if at < len(lines[0]) else reason
        return (f"Error parsing override {exc.override!r}: {reason}; quote a value that holds spaces, brackets "
                "or non-ASCII characters: key='...'")  # fmt: skip
    src = exc if isinstance(exc, OmegaConfBaseException) else exc.__cause__
    if isinstance(src, OmegaConfBaseException) and src.full_key and src.msg:
        return f"{src.full_key}: {src.msg.splitlines()[0]}"
    options = [o for o in getattr(exc, "options", None) or [] if not o.startswith("base_")]
    parts = [ln.strip().rstrip(".") for ln in str(exc).splitlines() if ln.strip() and not ln.startswith("See https")]
    line = ": ".join(parts[: 1 if options else 2]) or type(exc).__name__
    if options:
        line += f" (available: {', '.join(options)})"
    elif line.startswith("Error parsing override"):
        line += " (write key=value)"
    return line


def in_schema(cfg: DictConfig, key: str) -> bool:
    """`key` (dotted) is a field of its section's schema in a composed configuration, or lies in a section the
    schema leaves open (a plug-in's mapping)."""
    parent, _, last = key.rpartition(".")
    node = OmegaConf.select(cfg, parent, throw_on_missing=False) if parent else cfg
    if not isinstance(node, DictConfig):
        return False
    schema = OmegaConf.get_type(node)
    return last in {f.name for f in fields(schema)} if is_dataclass(schema) else True


def given_unused(overrides: list[str], unused: dict[str, str]) -> list[tuple[str, str]]:
    """The overrides (`key=value`, from the command line) that set an unused key (`checks.unused_keys`), with why."""
    out = []
    for o in overrides:
        key = o.split("=", 1)[0].lstrip("+~")
        hit = next((p for p in unused if key == p or key.startswith(p + ".")), None)
        if hit is not None:
            out.append((key, unused[hit]))
    return out
