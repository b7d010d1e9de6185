"""Paths as a reader uses them."""

from pathlib import Path


def shown(path) -> str:
    """``path`` relative to the working folder when inside it, else as given."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def standard_study(root: Path) -> Path:
    """The last finished standard study under ``root``: ``results/default`` once it has a summary, and
    ``results/ring-study`` (the previous one) while it is being rerun."""
    default = Path(root) / "results" / "default"
    return default if (default / "summary.json").exists() else Path(root) / "results" / "ring-study"
