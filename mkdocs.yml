# The documentation site: the pages of docs/ and an API reference generated from the docstrings.
# MkDocs with mkdocstrings (not Sphinx with numpydoc): the pages are Markdown already and stay
# readable on GitHub as they are, and mkdocstrings reads the docstrings statically (griffe), so
# building the reference imports nothing, needs no OpenCL device and runs in seconds.
# Build: pip install '.[docs]' && mkdocs build --strict (tests/test_docs_site.py does it).
site_name: normaltools
docs_dir: docs
site_dir: build/site
strict: true
validation:
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The commands from Python: library.md
  - Conventions: conventions.md
  - Guides:
      - Choosing options: choosing.md
      - Normal maps: normalmaps.md
      - GPU textures: blocks.md
      - Cube maps: cubemap.md
      - Tori: torus.md
      - Rendering: render.md
      - Baking: bake.md
      - The studio (in a browser): studio.md
      - Large images and clusters: scale.md
  - Reliability:
      - Writing files: publishing.md
      - Untrusted files: untrusted.md
      - Stability: stability.md
      - Troubleshooting: troubleshooting.md
  - Runtime and devices:
      - The OpenCL runtime: runtime.md
      - Devices: devices.md
  - Measurements:
      - Benchmarks: benchmarks.md
      - Numbers: numbers.md
  - API reference:
      - Overview: api/index.md
      - Height fields: api/height.md
      - Normal codecs and maps: api/normals.md
      - GPU textures: api/textures.md
      - Cube maps: api/cubemap.md
      - Surfaces, frames and rendering: api/surfaces.md
      - Baking and ray casting: api/bake.md
      - Files: api/io.md
      - The studio: api/studio.md
      - Runtime: api/runtime.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_if_no_docstring: false
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            merge_init_into_class: true
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
