"""The building blocks of every config section: the frozen :class:`Section` base, key documentation, number types."""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, model_validator


def key_doc(unit: str, note: str, meaning: str) -> Any:
    """The documentation of one config key, for the generated config reference (``edrm.config._reference``).

    Parameters
    ----------
    unit : str
        The SI unit, ``""`` for a dimensionless value or a name.
    note : str
        What the schema's constraints do not say about the allowed values (``""`` for nothing).
    meaning : str
        What the key does.

    Returns
    -------
    pydantic.fields.FieldInfo
        Metadata for ``Annotated[type, key_doc(...)]``: it changes no validation, only the JSON schema.
    """
    return Field(description=meaning, json_schema_extra={"unit": unit, "note": note})


PositiveFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegativeFloat = Annotated[float, Field(ge=0, allow_inf_nan=False)]
FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
PerJointPositive = PositiveFloat | Annotated[list[PositiveFloat], Field(min_length=1)]
PerJointNonNegative = NonNegativeFloat | Annotated[list[NonNegativeFloat], Field(min_length=1)]
PerJointFinite = FiniteFloat | Annotated[list[FiniteFloat], Field(min_length=1)]


class FrozenDict(dict):
    """A dict that refuses changes: the tables inside a frozen scenario."""

    def _refuse(self, *args: Any, **kwargs: Any) -> None:
        raise TypeError("a scenario is immutable: use Scenario.with_() to change it")

    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = __ior__ = _refuse  # type: ignore[assignment]

    def __reduce__(self) -> tuple:
        # pickle and deepcopy would rebuild a dict subclass item by item through __setitem__; the
        # constructor fills it without that (and the items, frozen themselves, reduce the same way)
        return (FrozenDict, (dict(self),))


class FrozenList(list):
    """A list that refuses changes: the arrays inside a frozen scenario."""

    def _refuse(self, *args: Any, **kwargs: Any) -> None:
        raise TypeError("a scenario is immutable: use Scenario.with_() to change it")

    __setitem__ = __delitem__ = __iadd__ = __imul__ = _refuse  # type: ignore[assignment]
    append = extend = insert = pop = remove = clear = sort = reverse = _refuse

    def __reduce__(self) -> tuple:
        # as FrozenDict.__reduce__: the constructor, not extend(), which unpickling would call
        return (FrozenList, (list(self),))


def _freeze(value: Any) -> Any:
    if isinstance(value, list) and not isinstance(value, FrozenList):
        return FrozenList(_freeze(item) for item in value)
    if isinstance(value, dict) and not isinstance(value, FrozenDict):
        return FrozenDict({key: _freeze(item) for key, item in value.items()})
    return value


class Section(BaseModel):
    """Base of every config section: frozen, strict types, unknown keys rejected by name.

    After validation its lists become :class:`FrozenList` and its tables :class:`FrozenDict`, so that nothing
    inside a scenario can change without passing validation again.
    """

    model_config = ConfigDict(frozen=True, extra="forbid", strict=True, populate_by_name=False)

    def model_post_init(self, context: Any, /) -> None:
        for name in type(self).model_fields:
            value = getattr(self, name)
            if isinstance(value, (list, dict)):
                object.__setattr__(self, name, _freeze(value))

    @model_validator(mode="before")
    @classmethod
    def _reject_unknown_keys(cls, data: Any) -> Any:
        if isinstance(data, dict):
            keys = [field.alias or name for name, field in cls.model_fields.items()]
            unknown = [key for key in data if key not in keys]
            if unknown:
                allowed = ", ".join(keys)
                names = ", ".join(repr(key) for key in unknown)
                raise ValueError(f"unknown key {names}; allowed keys: {allowed}")
        return data
