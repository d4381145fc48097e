"""`python -m predrl`: the Hydra app, in `predrl.experiment.cli` (this module only forwards)."""

from predrl.experiment.cli import cli

if __name__ == "__main__":
    cli()
