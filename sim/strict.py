"""The base of every configuration and file model: unknown keys, NaN and inf are errors."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class StrictModel(BaseModel):
    """A frozen pydantic model that forbids unknown keys and non-finite numbers, so a typo or
    a NaN in a file is an error naming the field, never a silent default."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)
