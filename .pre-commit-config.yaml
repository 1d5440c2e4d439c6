# pre-commit install   (after `make dev`); runs on every commit:
#   ruff on the lint-clean paths, generated/ byte-identical to a fresh codegen, the fast tests.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff check (lint-clean paths)
        entry: .venv/bin/ruff check
        language: system
        types: [python]
        files: ^(codegen/|sim/controllers/|sim/jsonio\.py$|firmware_shim/host/registration\.py$)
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
