"""The ``aif-cmab`` command line.

    aif-cmab run --scenario dynamic --runs 100 --steps 150 --out results/dynamic.nc
    aif-cmab plot results/dynamic.nc --out results/dynamic.png
    aif-cmab scene synth --out scene.nc
    aif-cmab scene load-envi CUBE.hdr --labels LABELS.hdr --out scene.nc
    aif-cmab instance build scene.nc --sites 10 --out instance.nc
    aif-cmab run --instance instance.nc

One module per command (:mod:`evaluation.cli.run`, ...), each with
``add_parser(sub)`` and ``handle(args)``; :mod:`evaluation.cli.main` builds
the parser and dispatches. Bad input ends with a one-line error and exit
status 2, never a traceback.
"""

from evaluation.cli.main import build_parser, main

__all__ = ["build_parser", "main"]
