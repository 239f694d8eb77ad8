"""The documentation matches the code: every config key and every CLI command is documented."""

import re
from pathlib import Path

from pydantic import BaseModel

from ubfmpc.cli import app
from ubfmpc.config import PLANT_PARAMS, Config


def _leaf_keys(model: type[BaseModel], prefix: str = "") -> list[str]:
    keys = []
    for name, field in model.model_fields.items():
        ann = field.annotation
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            keys += _leaf_keys(ann, f"{prefix}{name}.")
        else:
            keys.append(prefix + name)
    return keys


def test_every_config_key_is_documented() -> None:
    text = Path("docs/configuration.md").read_text()
    documented = set(re.findall(r"^\| `([\w.]+)` \|", text, flags=re.M))
    plant_params = {f"plant.params.{k}" for m in PLANT_PARAMS.values() for k in m.model_fields}
    assert documented == set(_leaf_keys(Config)) | plant_params


def test_every_command_is_in_the_readme() -> None:
    readme = Path("README.md").read_text()
    assert readme.lstrip().startswith("# ubfmpc")
    head = readme[:400]
    assert "make run" in head and "make test" in head
    for command in app.registered_commands:
        name = command.name or command.callback.__name__  # type: ignore[union-attr]
        assert f"ubfmpc {name}" in readme, name
