# pre-commit hooks (https://pre-commit.com): `pre-commit install` once, then every commit runs the
# checks of `make check` on what it changes. The hooks call the tools of the project's .venv
# (`make venv`), so their versions are the ones pyproject.toml pins.
repos:
  - repo: local
    hooks:
      - id: ruff-format
        name: ruff format
        entry: .venv/bin/ruff format --check
        language: system
        types: [python]
      - id: ruff-check
        name: ruff check
        entry: .venv/bin/ruff check
        language: system
        types: [python]
      - id: mypy
        name: mypy (pyproject.toml's settings)
        entry: .venv/bin/mypy
        language: system
        types: [python]
        pass_filenames: false
