# pre-commit hooks: the same checks as the fast lane of .ci/run, run with the tools pinned in
# environment.txt (`make setup` installs them into .venv/). Local hooks, so nothing is fetched.
#   .venv/bin/pip install pre-commit && .venv/bin/pre-commit install
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: .venv/bin/ruff check --force-exclude
        language: system
        types_or: [python, pyi]
      - id: ruff-format
        name: ruff format (lower layers)
        entry: .venv/bin/ruff format --force-exclude
        language: system
        types_or: [python, pyi]
        files: ^dexavatar/(config|paths|camera|staging|rotations)\.py$|^dexavatar/(body_model|anatomy|io)/
      - id: mypy
        name: mypy (lower layers)
        entry: .venv/bin/mypy
        language: system
        pass_filenames: false
        files: ^dexavatar/(config|paths|camera|staging|rotations)\.py$|^dexavatar/(body_model|anatomy|io)/|^pyproject\.toml$
