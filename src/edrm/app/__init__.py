"""The live design page (``edrm app``): re-simulate on every change of a gain, in the browser.

:class:`DesignSession` is the page's state without any web framework; :func:`serve_app` serves the Panel page
(needs ``pip install "edrm[app]"``).
"""

from typing import TYPE_CHECKING

from edrm._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "_session": ["Control", "DesignAnalysis", "DesignSession", "RunOutcome"],
        "_server": ["serve_app"],
    },
)

if TYPE_CHECKING:
    from edrm.app._server import serve_app
    from edrm.app._session import Control, DesignAnalysis, DesignSession, RunOutcome
