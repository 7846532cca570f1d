"""Params sections: one pydantic model per section of params.yaml (unknown keys are errors),
one module per stage (`prep`, `train`, ...); `sections.SECTIONS` maps every section name to
its model.

This file imports nothing on purpose: a stage imports only its own section's module, so its
dvc.yaml deps list only that schema file, and a change to another stage's params schema does
not rerun it (tests/test_project_files.py checks every stage lists the code it runs).
"""
