# The same lints as .ci/run, with the tools of the project's environment (pip install ".[test]"),
# so that a commit is checked by exactly the versions CI uses: pre-commit install
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: ruff check --force-exclude
        language: system
        types_or: [python, pyi]
        require_serial: true
      - id: ruff-format
        name: ruff format --check
        entry: ruff format --check --force-exclude
        language: system
        types_or: [python, pyi]
        require_serial: true
      - id: mypy
        name: mypy python/beetlecal
        entry: python -m mypy python/beetlecal
        language: system
        types_or: [python, pyi]
        pass_filenames: false
