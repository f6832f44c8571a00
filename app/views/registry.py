"""The dashboard's tabs, in order: add a tab with one line in :data:`TABS`.

Each entry is a :class:`app.views.TabView` subclass with a no-argument constructor; every
session gets its own instances (:func:`make_tabs`). The tabs are imported here, so a tab that
cannot be imported fails the import of the dashboard (and every test of it).
"""

from __future__ import annotations

from . import TabView
from .allan import AllanView
from .compare import CompareView
from .consistency import ConsistencyView
from .errors import ErrorsView
from .estimates import EstimatesView
from .explore import ExploreTab
from .gain import GainView
from .innovations import InnovationsView
from .ins import InsView
from .lab import LabView
from .model import ModelView
from .smoother import SmootherView
from .step import StepView
from .truth import TruthView

__all__ = ["TABS", "make_tabs"]

#: The tabs of a new dashboard, left to right.
TABS: tuple[type[TabView], ...] = (
    EstimatesView,
    LabView,
    TruthView,
    ErrorsView,
    InsView,
    SmootherView,
    CompareView,
    ModelView,
    StepView,
    GainView,
    InnovationsView,
    ConsistencyView,
    AllanView,
    ExploreTab,
)


def make_tabs(tabs: tuple[type[TabView], ...] = TABS) -> list[TabView]:
    """New instances of the tab classes ``tabs`` (one set per session)."""
    return [cls() for cls in tabs]
