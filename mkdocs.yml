# The documentation site: `make docs` builds it into var/site/ (strict: a warning, such as a broken link, fails it).
site_name: IFR-Explore as a service
site_description: IFR-Explore (ICLR 2022) as a client-server system, on CPUs
docs_dir: docs
site_dir: var/site
strict: true
use_directory_urls: false

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
  palette:
    scheme: default

markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.superfences

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Architecture: architecture.md
  - API: api.md
  - Configuration: configuration.md
  - Command line: cli.md
  - Benchmark: benchmark.md
  - Training: training.md
  - Results: results.md
  - Remote evaluation: remote-evaluation.md
  - Websocket protocols: protocols.md
  - Speed: speed.md
  - Past one machine: scale-out.md
  - Reference: reference.md
