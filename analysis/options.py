"""Figure options of `python -m analysis` (the paper's style is the default).

    --stat mean|median         line and band of the cost figures: mean with its Student-t 95 %
                               interval (default), or median with a seeded bootstrap 95 %
                               interval (scipy.stats.bootstrap, BCa) for heavy-tailed costs
    --cost-axis auto|log|linear  auto: logarithmic when the plotted costs span > 2 decades
    --format png,pdf,svg       file formats of every figure (default png,pdf)
    --figsize W,H              size of the cost, parking and paired figures in inches
    --column                   one-column paper figure: 3.4 x 2.6 in, small fonts, legend below
"""

from __future__ import annotations

from dataclasses import dataclass

STATS = ("mean", "median")
COST_AXES = ("auto", "log", "linear")
FORMATS = ("png", "pdf", "svg")
COLUMN_FIGSIZE = (3.4, 2.6)
BOOTSTRAP_SEED = 0
BOOTSTRAP_RESAMPLES = 9999


class OptionError(ValueError):
    """A figure option out of its allowed values; the message is one line."""


@dataclass(frozen=True)
class FigureOptions:
    stat: str = "mean"
    cost_axis: str = "auto"
    formats: tuple[str, ...] = ("png", "pdf")
    figsize: tuple[float, float] | None = None  # None: each figure's own size
    column: bool = False
    seed: int = BOOTSTRAP_SEED

    def __post_init__(self):
        if self.stat not in STATS:
            raise OptionError(f"--stat {self.stat}: allowed are {', '.join(STATS)}")
        if self.cost_axis not in COST_AXES:
            raise OptionError(f"--cost-axis {self.cost_axis}: allowed are "
                              f"{', '.join(COST_AXES)}")
        if not self.formats or any(f not in FORMATS for f in self.formats):
            raise OptionError(f"--format {','.join(self.formats)}: allowed is a comma-separated "
                              f"list of {', '.join(FORMATS)}")

    def size(self, default: tuple[float, float]) -> tuple[float, float]:
        if self.figsize is not None:
            return self.figsize
        return COLUMN_FIGSIZE if self.column else default

    @property
    def font_scale(self) -> float:
        return 0.6 if self.column else 0.9


def parse_formats(text: str) -> tuple[str, ...]:
    out = tuple(f.strip().lower().lstrip(".") for f in text.split(",") if f.strip())
    bad = [f for f in out if f not in FORMATS]
    if bad or not out:
        raise OptionError(f"--format {text}: allowed is a comma-separated list of "
                          f"{', '.join(FORMATS)}")
    return tuple(dict.fromkeys(out))


def parse_figsize(text: str) -> tuple[float, float]:
    try:
        width, height = (float(x) for x in text.split(","))
    except ValueError:
        raise OptionError(f"--figsize {text}: give width,height in inches, e.g. 3.4,2.6") \
            from None
    if not (0.5 <= width <= 50 and 0.5 <= height <= 50):
        raise OptionError(f"--figsize {text}: width and height must lie in [0.5, 50] inches")
    return (width, height)
