# pre-commit install   (after `make dev`); runs on every commit:
#   ruff check and ruff format --check on every Python file, mypy on codegen/, generated/
#   byte-identical to a fresh codegen, the fast tests.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check
        entry: .venv/bin/ruff check
        language: system
        types: [python]
      - id: ruff-format
        name: ruff format --check
        entry: .venv/bin/ruff format --check
        language: system
        types: [python]
      - id: mypy
        name: mypy codegen/
        entry: .venv/bin/mypy
        language: system
        pass_filenames: false
        files: ^codegen/
      - id: codegen-check
        name: make codegen-check
        entry: make codegen-check
        language: system
        pass_filenames: false
        files: ^(codegen/|configs/|generated/)
      - id: test-fast
        name: make test-fast
        entry: make test-fast
        language: system
        pass_filenames: false
        stages: [pre-commit]
