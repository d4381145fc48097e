site_name: predrl
site_description: Effects of sampling time, prediction step and horizon in predictive reinforcement learning, benchmarked
docs_dir: docs
site_dir: site
use_directory_urls: false  # the built site works from file:// without a server
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
  palette:
    scheme: default
hooks:
  - docs/hooks/site.py
exclude_docs: |
  hooks/
  example_system/
  *.py
markdown_extensions:
  - tables
  - admonition
  - attr_list
  - md_in_html
  - pymdownx.superfences
  - pymdownx.details
  - toc:
      permalink: true
validation:
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Running sweeps: sweeps.md
  - Configuration reference: configuration.md
  - Output layout: output.md
  - Systems: systems.md
  - Agents and the engine: agents.md
  - Analysis and statistics: analysis.md
  - Reproduction choices and the ablation: reproduction.md
  - "rcognita's SLSQP, compiled": rcognita-speed.md
  - Benchmark: benchmark.md
  - Speed choices: speed.md
  - Results: results.md
  - More:
      - Beyond the paper: beyond-the-paper.md
      - Aggregate metrics: aggregate-metrics.md
      - Search instead of grid: search.md
      - Equivalence of two result sets: equivalence.md
      - Checking your own system: plugin-checks.md
      - The config hash: config-hash.md
      - Troubleshooting: troubleshooting.md
      - "Design note: regelum-control's agents": design/agents-regelum.md
