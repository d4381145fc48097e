# <your conf folder>/agent/mpcq.yaml (add the folder to hydra.searchpath; run with agent=mpcq)
name: mpcq
module: mpcq.py       # an importable module path, or a .py file (relative: to the directory
#                       the command runs in)
