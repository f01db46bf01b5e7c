"""What the benchmark scripts print about the machine they ran on (shared by them)."""

from __future__ import annotations


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo, or "unknown" where there is none."""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


def write_report(out_root, name: str, text: str) -> None:
    """Print a script's tables and write them to OUT/<name>/<name>.md."""
    print(text)
    out = out_root / name
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{name}.md").write_text(text + "\n")
