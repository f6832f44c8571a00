"""Bokeh's property system: serializing a model without making the default of every property
left unset, and three per-class answers it works out again for every new model. Part of
:mod:`app.server.internals`.

Patches ``set_values_only`` and ``class_answers``: each only makes Bokeh cheaper, with the same
results; where one does not apply, Bokeh's own code runs."""

from __future__ import annotations

from .base import InternalsChanged, apply_patch

__all__ = ["QUERY_NAMES", "check", "remember_class_answers", "serialize_set_values_only"]


def serialize_set_values_only() -> None:
    """Make Bokeh serialize a model without computing the default of every property it leaves
    out.

    ``HasProps.query_properties_with_values(include_defaults=False)``, which serializes every
    model a pull or a patch sends, gets the value of *every* property and only then drops those
    neither set nor an unstable default: Bokeh's comment there says it gets the value first only
    because "there's currently no reliable way of checking if a property is unset". Each such
    default is made afresh, copied and validated, for nothing: most of the server's time of a
    tab shown again and of a page's pull (``doc.to_json()``). The replacement keeps the same
    result (same keys, same values, in the same order; ``tests/test_internals.py`` compares
    both on every model of a page) and the one thing the early read was for: a required
    property (no default) left unset still raises ``UnsetValueError``.
    Internal: replaces the method on ``bokeh.core.has_props.HasProps``; reads ``_property_values``,
    ``_unstable_default_values`` and ``Property._default``. ``include_defaults=True`` calls
    go to Bokeh's own. Idempotent; patch ``set_values_only``.
    """
    apply_patch("set_values_only", _serialize_set_values_only)


def _serialize_set_values_only() -> None:
    from bokeh.core.has_props import HasProps
    from bokeh.core.property.singletons import Undefined
    from bokeh.core.property.wrappers import PropertyValueContainer

    original = HasProps.__dict__.get("query_properties_with_values")
    if original is None:
        raise InternalsChanged("bokeh.core.has_props.HasProps.query_properties_with_values is gone")
    if getattr(original, "inscore_set_values_only", False):
        return

    def query_properties_with_values(self, query, *, include_defaults: bool = True,
                                     include_undefined: bool = False) -> dict:
        if include_defaults:
            return original(self, query, include_defaults=True, include_undefined=include_undefined)
        selected = set(self._property_values) | set(self._unstable_default_values)
        themed = self.themed_values()
        themed_keys = set(themed) if themed is not None else set()
        selected |= themed_keys
        result = {}
        for key in self.properties(_with_props=True):
            descriptor = self.lookup(key)
            if not query(descriptor):
                continue
            if key not in selected:  # a default left out: read only a required one (it raises)
                if not include_undefined and descriptor.property._default is Undefined:
                    descriptor.get_value(self)
                continue
            value = descriptor.get_value(self)
            if key not in themed_keys and isinstance(value, PropertyValueContainer) \
                    and key in self._unstable_default_values:
                continue
            result[key] = value
        return result

    query_properties_with_values.inscore_set_values_only = True
    query_properties_with_values.__wrapped__ = original
    query_properties_with_values.__doc__ = original.__doc__
    HasProps.query_properties_with_values = query_properties_with_values


def remember_class_answers() -> None:
    """Make Bokeh remember, per class, three answers it works out afresh for every property of
    every new model, though they depend on the class alone.

    - ``PropertyDescriptor.has_unstable_default(obj)``: the property's kind and
      ``type(obj).__overridden_defaults__`` (set once, when the metaclass makes the class); asked
      for every property of every model in ``HasProps.__init__``;
    - ``HasProps._overridden_defaults()``: the merge of ``__overridden_defaults__`` over the
      class's MRO, made at every default read (``Property.themed_default``, its only caller,
      which only reads it);
    - ``HasProps.themed_values()``: ``getattr(self, "__themed_values__", None)``, which for a
      model with no theme (every model here: the document's theme is empty) goes through
      ``HasProps.__getattr__`` and an ``AttributeError``; ``apply_theme`` stores it in the
      instance's ``__dict__``, where it is now read.

    Remembered, they make a new page's build markedly cheaper. Same answers:
    ``tests/test_internals.py`` compares each with Bokeh's on every model and property of a page.
    Internal: replaces the two methods and the classmethod on ``PropertyDescriptor`` and
    ``HasProps``; reads ``__overridden_defaults__`` and ``__themed_values__``. Idempotent; patch
    ``class_answers`` (Bokeh 3.9: Bokeh 3.10 keeps the first two per class itself,
    ``bokeh.core.has_props._PropertyInfo``).
    """
    apply_patch("class_answers", _remember_class_answers)


def _remember_class_answers() -> None:
    from bokeh.core.has_props import HasProps
    from bokeh.core.property.descriptors import PropertyDescriptor

    unstable = PropertyDescriptor.__dict__.get("has_unstable_default")
    overridden = HasProps.__dict__.get("_overridden_defaults")
    themed = HasProps.__dict__.get("themed_values")
    if unstable is None or not isinstance(overridden, classmethod) or themed is None:
        raise InternalsChanged("bokeh PropertyDescriptor.has_unstable_default / "
                               "HasProps._overridden_defaults / HasProps.themed_values are gone")
    if getattr(unstable, "inscore_per_class", False):
        return
    unstable_of: dict = {}
    overridden_of: dict = {}

    def has_unstable_default(self, obj) -> bool:
        key = (self, type(obj))
        answer = unstable_of.get(key)
        if answer is None:
            answer = unstable_of[key] = unstable(self, obj)
        return answer

    def _overridden_defaults(cls) -> dict:
        answer = overridden_of.get(cls)
        if answer is None:
            answer = overridden_of[cls] = overridden.__func__(cls)
        return answer

    def themed_values(self):
        return self.__dict__.get("__themed_values__")

    for new, old in ((has_unstable_default, unstable), (_overridden_defaults, overridden.__func__),
                     (themed_values, themed)):
        new.inscore_per_class = True
        new.__wrapped__ = old
        new.__doc__ = old.__doc__
    PropertyDescriptor.has_unstable_default = has_unstable_default
    HasProps._overridden_defaults = classmethod(_overridden_defaults)
    HasProps.themed_values = themed_values


#: What :func:`serialize_set_values_only` repeats of Bokeh's ``query_properties_with_values``.
QUERY_NAMES = ("selected_keys = set(self._property_values.keys()) | "
               "set(self._unstable_default_values.keys())", "themed_keys = set(themed_values.keys())",
               "value = descriptor.get_value(self)",
               "if key not in selected_keys:",
               "if isinstance(value, PropertyValueContainer) and key in self._unstable_default_values:")


def check() -> None:
    """Raise :class:`InternalsChanged` if Bokeh's methods this module replaces no longer read what
    the replacements repeat (their source, Bokeh's own once replaced)."""
    import inspect

    from bokeh.core.has_props import HasProps

    query = HasProps.query_properties_with_values
    query = getattr(query, "__wrapped__", query)  # (Bokeh's own, once serialize_set_values_only ran)
    for text in QUERY_NAMES:
        if text not in inspect.getsource(query):
            raise InternalsChanged(f"HasProps.query_properties_with_values no longer has {text!r}")
    from bokeh.core.property.descriptors import PropertyDescriptor

    from .base import verified

    if not verified("class_answers"):
        return
    sources = {PropertyDescriptor.has_unstable_default: "obj.__overridden_defaults__.get(self.name, None)",
               HasProps.themed_values: "getattr(self, '__themed_values__', None)",
               HasProps._overridden_defaults: 'getattr(c, "__overridden_defaults__", {})',
               HasProps.apply_theme: "setattr(self, '__themed_values__', property_values)"}
    for method, text in sources.items():
        method = getattr(method, "__func__", method)
        method = getattr(method, "__wrapped__", method)  # (Bokeh's own, once replaced)
        if text not in inspect.getsource(method):
            raise InternalsChanged(f"bokeh {method.__qualname__} no longer has {text!r}")
