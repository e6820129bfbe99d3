"""The design page in Panel: controls on the left, the run's plots, metrics and analysis on the right.

One :class:`DesignPage` per browser tab, on its own :class:`~edrm.app.DesignSession`. Every widget edits one
key of the session; an accepted change re-simulates on the compiled core and updates the plots, the metrics
table and the analysis in one batch (``hold``), so the browser redraws once per change. The metrics are
plain text in an HTML table: each value's cell carries the exact float (``data-value``) beside the rounded
one it shows.
"""

from __future__ import annotations

import asyncio
import html
import io
import logging
import math
from typing import Any, cast

import numpy as np
import panel as pn
from bokeh.models import ColumnDataSource
from bokeh.models.annotations import Title
from bokeh.plotting import figure

from edrm.analysis._closed_loop import eigenvalues_text
from edrm.app._session import GAINS_FIELDS, PRESET_KEY, Control, DesignSession, RunOutcome
from edrm.config import Scenario
from edrm.control._registry import controller_names

_log = logging.getLogger("edrm.app")

#: At most this many samples of a run are sent to the browser per curve (every k-th sample).
MAX_PLOT_SAMPLES = 4000
#: Plants of the quick Monte Carlo study, unless the page's field says otherwise.
DEFAULT_MONTE_CARLO_TRIALS = 200
#: The metrics table's rows: key of ``Metrics``, label, unit shown, scale from SI.
METRIC_ROWS = (
    ("rms_task_error_m", "rms task error", "mm", 1e3),
    ("max_task_error_m", "max task error", "mm", 1e3),
    ("rms_path_error_m", "rms path error", "mm", 1e3),
    ("max_path_error_m", "max path error", "mm", 1e3),
    ("rms_orientation_error_rad", "rms orientation error", "mrad", 1e3),
    ("max_orientation_error_rad", "max orientation error", "mrad", 1e3),
    ("max_abs_voltage_V", "max |u|", "V", 1.0),
    ("rms_voltage_V", "rms u", "V", 1.0),
    ("voltage_total_variation_V", "total variation of u", "V", 1.0),
    ("saturated_fraction", "samples at a limit (voltage or current)", "%", 100.0),
    ("final_time_s", "simulated time", "s", 1.0),
)
_JOINT_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2")
_STYLE = """
.edrm-error { color: #b00020; font-size: 12px; white-space: pre-wrap; margin: 0 0 6px 0; }
table.edrm-metrics { border-collapse: collapse; font-size: 13px; }
table.edrm-metrics td { padding: 2px 10px; border-bottom: 1px solid #ddd; }
table.edrm-metrics td.value { text-align: right; font-variant-numeric: tabular-nums; }
.edrm-status { font-size: 13px; color: #333; }
.edrm-analysis { font-size: 13px; }
"""


def _stride(samples: int) -> int:
    return max(1, math.ceil(samples / MAX_PLOT_SAMPLES))


def metrics_html(metrics: dict[str, Any]) -> str:
    """The metrics as an HTML table, one row per metric: the value to 6 digits, the exact float in ``data-value``."""
    rows = []
    for key, label, unit, scale in METRIC_ROWS:
        value = metrics.get(key)
        if value is None:
            continue
        shown = f"{value * scale:.6g}"
        rows.append(
            f'<tr data-key="{key}"><td>{html.escape(label)}</td>'
            f'<td class="value" data-value="{value!r}">{shown}</td><td>{unit}</td></tr>'
        )
    return '<table class="edrm-metrics">' + "".join(rows) + "</table>"


def analysis_html(session: DesignSession) -> str:
    """The eigenvalues of Lambda - Psi mu (eq. 33) and the bound factor of eq. (37), per task axis."""
    analysis = session.analysis()
    if analysis.message:
        return f'<div class="edrm-analysis edrm-error">{html.escape(analysis.message)}</div>'
    rows = []
    for name, values, bound in zip(analysis.axis_names, analysis.eigenvalues, analysis.bound_factors, strict=True):
        rows.append(
            f"<tr><td>{html.escape(name)}</td><td>{eigenvalues_text(values, '.4g')}</td><td>{bound:.4g}</td></tr>"
        )
    return (
        "<div class=\"edrm-analysis\"><b>Paper's controller: Z' = (Λ − Ψμ) Z</b> (eq. 33–37)"
        '<table class="edrm-metrics"><tr><th>axis</th><th>eigenvalues of Λ − Ψμ (1/s)</th>'
        "<th>bound factor 2λmax(P)/λmin(Q)</th></tr>" + "".join(rows) + "</table>"
        "‖Z‖ is ultimately below the bound factor times ‖Ξ‖ (Q = I).</div>"
    )


def _step(value: Any) -> float:
    """The arrow-key step of a number field: a tenth of the value's decade."""
    if not isinstance(value, int | float) or value == 0 or not math.isfinite(value):
        return 0.1
    return 10.0 ** math.floor(math.log10(abs(value))) / 10.0


class DesignPage:
    """The page of one browser tab.

    Parameters
    ----------
    scenario : Scenario
        Where the page starts (``edrm app SCENARIO``).
    """

    def __init__(self, scenario: Scenario) -> None:
        self.session = DesignSession(scenario)
        self._syncing = False
        self.widgets: dict[str, Any] = {}
        self.messages: dict[str, pn.pane.HTML] = {}
        self.rows: dict[str, pn.Column] = {}
        self.last: RunOutcome | None = None
        self._build_plots()
        self.status = pn.pane.HTML("", css_classes=["edrm-status"], sizing_mode="stretch_width")
        self.metrics = pn.pane.HTML("", sizing_mode="stretch_width")
        self.analysis = pn.pane.HTML("", sizing_mode="stretch_width")
        self.trials = pn.widgets.IntInput(label="plants", value=DEFAULT_MONTE_CARLO_TRIALS, start=2, width=110)
        self.mc_button = pn.widgets.Button(label="Run a quick Monte Carlo", color="primary", width=220)
        self.mc_button.on_click(self._monte_carlo)
        self.mc_progress = pn.indicators.Progress(value=0, max=100, visible=False, width=320)
        self.mc_summary = pn.pane.HTML("", sizing_mode="stretch_width")
        self.mc_plot = pn.pane.Matplotlib(None, tight=True, format="png", dpi=96, visible=False, width=760)
        self.download = pn.widgets.FileDownload(
            callback=self._toml_file, filename="scenario.toml", label="Download scenario TOML",
            color="success", width=240,
        )  # fmt: skip
        self.controls = pn.Column(width=360, scroll=True, sizing_mode="stretch_height")
        self._build_controls()
        self.layout = pn.Row(
            self.controls,
            pn.Column(
                pn.pane.HTML("<h2 style='margin:4px 0'>edrm design page</h2>"),
                self.status,
                pn.Row(self.path_plot, pn.Column(self.metrics, self.analysis, width=520)),
                pn.Row(self.error_plot, self.voltage_plot),
                pn.Row(self.download, self.trials, self.mc_button, self.mc_progress),
                self.mc_summary,
                self.mc_plot,
                sizing_mode="stretch_width",
            ),
            stylesheets=[_STYLE],
            sizing_mode="stretch_both",
        )
        self._rerun()

    # ---- controls ----------------------------------------------------------------------------------------------

    def _widget(self, control: Control) -> Any:
        value = self.session.value(control.key)
        name = control.label
        widget: Any
        if control.kind == "choice":
            widget = pn.widgets.Select(label=name, options=list(control.choices), value=value, width=320)
        elif control.kind == "bool":
            widget = pn.widgets.Checkbox(label=name, value=bool(value), width=320)
        elif control.kind == "int":
            widget = pn.widgets.IntInput(label=name, value=value, width=320)
        elif control.kind in ("float", "optional-float"):
            widget = pn.widgets.FloatInput(label=name, value=value, step=_step(value), width=320)
        else:
            widget = pn.widgets.TextInput(label=name, value=value, width=320)
        widget.param.watch(lambda event, key=control.key: self._changed(key, event.new), "value")
        return widget

    def _build_controls(self) -> None:
        self.widgets, self.messages, self.rows = {}, {}, {}
        sections: dict[str, list[Any]] = {}
        for control in self.session.controls:
            widget = self._widget(control)
            message = pn.pane.HTML("", css_classes=["edrm-error"], visible=False, margin=(0, 10))
            row = pn.Column(widget, message, margin=0)
            self.widgets[control.key], self.messages[control.key], self.rows[control.key] = widget, message, row
            sections.setdefault(control.section, []).append(row)
        titles = {
            "scenario": "Scenario", "controller": "Controller", "proposed": "Paper's controller (eq. 28–32)",
            "model": "Nominal model and payload", "drive": "Drive", "sampling": "Sampling and sensors",
        }  # fmt: skip
        cards = []
        for section, rows in sections.items():
            title = titles.get(section, f"Gains of {section}")
            cards.append(pn.Card(*rows, title=title, width=345, collapsible=True, name=f"section-{section}"))
        self.cards = dict(zip(sections, cards, strict=True))
        self.controls.objects = cards
        self._show_relevant()

    def _show_relevant(self) -> None:
        """Only the running controller's gains; for the paper's, only the field of its gains method."""
        kind = self.session.kind
        method = self.session.data["controller"]["gains"]["method"]
        for section, card in self.cards.items():
            if section in controller_names():  # the paper's controller or a baseline's [controllers.NAME] table
                card.visible = section == kind
        for chosen, key in GAINS_FIELDS.items():
            self.rows[key].visible = chosen == method

    def _sync(self) -> None:
        """Every widget to the applied value (after an accepted change, which may change others, e.g. p the poles)."""
        self._syncing = True
        try:
            for key, widget in self.widgets.items():
                value = self.session.value(key)
                if widget.value != value:
                    widget.value = value
        finally:
            self._syncing = False
        self._show_relevant()

    def _show_errors(self) -> None:
        for key, pane in self.messages.items():
            text = self.session.errors.get(key, "")
            pane.object = f'<div data-error-for="{html.escape(key)}">{html.escape(text)}</div>' if text else ""
            pane.visible = bool(text)

    def _changed(self, key: str, value: Any) -> None:
        if self._syncing:
            return
        try:
            accepted = self.session.set(key, value)
            with pn.io.hold():
                if accepted and key == PRESET_KEY:
                    self._build_controls()
                elif accepted:
                    self._sync()
                self._show_errors()
                if accepted:
                    self._rerun()
                else:
                    self.status.object = self._status_text(note=f"not applied: {key} (see the message by its field)")
        except Exception:  # the page must keep serving: the traceback goes to the server's log only
            _log.exception("edrm app: a change of %s failed", key)
            self.status.object = self._status_text(note=f"internal error while applying {key}; see the server's log")

    # ---- the run -----------------------------------------------------------------------------------------------

    def _build_plots(self) -> None:
        self.path_source = ColumnDataSource({"x": [], "y": []}, name="edrm-path-source")
        self.reference_source = ColumnDataSource({"x": [], "y": []}, name="edrm-reference-source")
        self.error_source = ColumnDataSource({"t": [], "error_mm": []}, name="edrm-error-source")
        self.voltage_source = ColumnDataSource(
            {"t": [], "u": [], "colour": [], "joint": []}, name="edrm-voltage-source"
        )
        self.limit_source = ColumnDataSource({"t": [], "u": []}, name="edrm-limit-source")
        path = figure(
            title="path", width=440, height=400, match_aspect=True, x_axis_label="x (m)", y_axis_label="y (m)"
        )
        path.line("x", "y", source=self.reference_source, line_dash="dashed", color="#888888", legend_label="desired")
        path.line("x", "y", source=self.path_source, color="#1f77b4", legend_label="tip")
        path.legend.location = "top_left"
        error = figure(
            title="task error |h − h_d|", width=520, height=300, y_axis_type="log", x_axis_label="t (s)",
            y_axis_label="mm",
        )  # fmt: skip
        error.line("t", "error_mm", source=self.error_source, color="#1f77b4")
        voltage = figure(title="armature voltages u", width=520, height=300, x_axis_label="t (s)", y_axis_label="V")
        voltage.multi_line("t", "u", source=self.voltage_source, color="colour", legend_field="joint")
        voltage.multi_line("t", "u", source=self.limit_source, color="#444444", line_dash="dotted")
        voltage.legend.location = "top_right"
        self.path_plot = pn.pane.Bokeh(path)
        self.error_plot = pn.pane.Bokeh(error)
        self.voltage_plot = pn.pane.Bokeh(voltage)
        self._path_figure = path
        self._path_title = cast(Title, path.title)

    def _status_text(self, *, note: str = "") -> str:
        last = self.last
        number = last.number if last else 0
        parts = [f"<b>{html.escape(self.session.scenario.name)}</b>, controller {html.escape(self.session.kind)}"]
        if last is not None:
            if last.result is None:
                parts.append(f"run {number} could not start")
            else:
                parts.append(f"run {number}: simulated in {last.elapsed_s * 1e3:.0f} ms")
            if last.message:
                parts.append(f"<span class='edrm-error'>{html.escape(last.message)}</span>")
        if note:
            parts.append(html.escape(note))
        return f'<div class="edrm-status" data-run="{number}">' + " · ".join(parts) + "</div>"

    def _rerun(self) -> None:
        outcome = self.session.run()
        self.last = outcome
        with pn.io.hold():
            self._plot(outcome)
            self.metrics.object = metrics_html(outcome.metrics)
            self.analysis.object = analysis_html(self.session)
            self.status.object = self._status_text()
            self.download.filename = f"{self.session.scenario.name}.toml"

    def _plot(self, outcome: RunOutcome) -> None:
        result = outcome.result
        if result is None:
            sources = (
                self.path_source,
                self.reference_source,
                self.error_source,
                self.voltage_source,
                self.limit_source,
            )
            for source in sources:
                source.data = {name: [] for name in source.data}
            return
        k = _stride(result.t.size)
        t = result.t[::k]
        axes = list(result.task_axes)
        position = [axes.index(name) for name in ("x", "y", "z") if name in axes]
        first, second = [*position, 0, 1][:2] if len(position) < 2 else position[:2]
        self._path_title.text = "path" if len(position) < 3 else f"path ({axes[first]}–{axes[second]} projection)"
        self._path_figure.xaxis.axis_label = f"{axes[first]} (m)"
        self._path_figure.yaxis.axis_label = f"{axes[second]} (m)"
        self.path_source.data = {"x": result.h[::k, first], "y": result.h[::k, second]}
        self.reference_source.data = {"x": result.path[::k, first], "y": result.path[::k, second]}
        error = np.linalg.norm(result.task_error[::k][:, position], axis=1) * 1e3
        self.error_source.data = {"t": t, "error_mm": np.where(error > 0, error, np.nan)}  # a log axis: 0 left out
        joints = result.u.shape[1]
        self.voltage_source.data = {
            "t": [t] * joints, "u": [result.u[::k, j] for j in range(joints)],
            "colour": [_JOINT_COLOURS[j % len(_JOINT_COLOURS)] for j in range(joints)],
            "joint": [f"u{j + 1}" for j in range(joints)],
        }  # fmt: skip
        limit = result.voltage_limit
        ends = [t[0], t[-1]] if t.size else []
        self.limit_source.data = (
            {"t": [ends, ends], "u": [[limit, limit], [-limit, -limit]]} if limit else {"t": [], "u": []}
        )

    # ---- the buttons -------------------------------------------------------------------------------------------

    def _toml_file(self) -> io.StringIO:
        return io.StringIO(self.session.toml())

    async def _monte_carlo(self, _event: Any = None) -> None:
        trials = self.trials.value
        if not isinstance(trials, int) or trials < 2:
            self.mc_summary.object = "<div class='edrm-error'>plants: an integer ≥ 2 is required</div>"
            return
        done = [0]

        def progress(count: int, total: int) -> None:
            done[0] = count

        self.mc_button.disabled = True
        self.mc_progress.visible, self.mc_progress.max, self.mc_progress.value = True, trials, 0
        self.mc_summary.object = f"<div class='edrm-status'>Monte Carlo: {trials} sampled plants …</div>"
        try:
            task = asyncio.get_running_loop().run_in_executor(
                None, lambda: self.session.monte_carlo(trials, progress=progress)
            )
            while not task.done():
                await asyncio.sleep(0.2)
                self.mc_progress.value = done[0]
            study = await task
            self._show_monte_carlo(study)
        except Exception as error:  # a study that cannot start (its own message); the page keeps serving
            _log.exception("edrm app: the Monte Carlo study failed")
            self.mc_summary.object = f"<div class='edrm-error'>Monte Carlo: {html.escape(str(error))}</div>"
        finally:
            self.mc_button.disabled = False
            self.mc_progress.visible = False

    def _show_monte_carlo(self, study: Any) -> None:
        from edrm.plotting import plot_monte_carlo_boxes

        ok = study.status == "ok"
        error = study.metric("rms_task_error_m")[ok]
        summary = (
            f"<div class='edrm-status' data-monte-carlo='{study.trials}'>Monte Carlo of {study.trials} sampled plants "
            f"(seed 0): {study.failures} failed; rms task error median {np.median(error) * 1e3:.4g} mm, "
            f"p95 {np.percentile(error, 95) * 1e3:.4g} mm</div>"
            if error.size
            else f"<div class='edrm-error'>Monte Carlo: all {study.trials} trials failed</div>"
        )
        with pn.io.hold():
            self.mc_summary.object = summary
            self.mc_plot.object = plot_monte_carlo_boxes(study)
            self.mc_plot.visible = True


def page(scenario: Scenario) -> pn.viewable.Viewable:
    """A new page for one browser tab (Panel calls this per session)."""
    return DesignPage(scenario).layout


__all__ = ["DEFAULT_MONTE_CARLO_TRIALS", "METRIC_ROWS", "DesignPage", "analysis_html", "metrics_html", "page"]
