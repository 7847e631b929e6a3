# pre-commit install: ruff and mypy before every commit, the same commands as `make lint`.
# Local hooks with the tools of the project's environment (`make lint` installs the `lint`
# extra into .venv): nothing is downloaded. Run them on everything with `pre-commit run --all-files`.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: .venv/bin/ruff check src tests benchmarks blender
        language: system
        types: [python]
        pass_filenames: false
      - id: mypy
        name: mypy (core, field, quad, io)
        entry: .venv/bin/mypy
        language: system
        types: [python]
        pass_filenames: false
