site_name: lrmpc
site_description: Socially aware robot navigation in crowds (LR-MPC and its baselines)
docs_dir: docs
site_dir: build/site
strict: true
theme:
  name: material
  features: [navigation.sections, content.code.copy]
hooks:
  - .ci/mkdocs_hooks.py
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            heading_level: 3
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
validation:
  links:
    not_found: warn
    anchors: warn
nav:
  - Home: index.md
  - Run a benchmark: benchmark.md
  - Methods: methods.md
  - Write your own world: worlds.md
  - The simulator: simulator.md
  - Real crowds: real-crowds.md
  - CrowdNav: crowdnav.md
  - Train a risk model: training.md
  - Outcome labels: outcome-labels.md
  - Use it as a library: library.md
  - Gymnasium and SB3: gymnasium.md
  - Recordings for Foxglove: foxglove.md
  - A Ray cluster: ray.md
  - Performance: performance.md
  - Reliability: reliability.md
  - Benchmarks: benchmarks.md
  - Model cards:
      - penn_outcome.pt (lr-mpc): models/penn_outcome.md
      - penn.pt (lr-mpc-paper): models/penn.md
      - attn_rnn.pt: models/attn_rnn.md
  - Results: results/README.md
  - Studies:
      - studies/index.md
      - studies/tuning.md
      - studies/prediction.md
      - studies/penn-paper-recipe.md
      - studies/flagship-risk.md
      - studies/world-sweep.md
      - studies/real-crowds-as-recorded.md
      - studies/obstacle-dawdling.md
      - studies/warm-start.md
      - studies/evade.md
      - studies/stage-cost.md
      - studies/crossing-data.md
      - studies/outcome-rollout-speed.md
      - studies/outcome-scale.md
      - studies/ray-overhead.md
      - studies/fault-sweep-and-soak.md
  - API reference: api.md
