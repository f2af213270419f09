"""Plain OpenCV charts for evaluation figures (no plotting library in the runtime)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from service.io import codecs

PALETTE = [
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
]
_FONT = cv2.FONT_HERSHEY_SIMPLEX


def _text(img: np.ndarray, text: str, org: tuple[int, int], scale: float = 0.45) -> None:
    cv2.putText(img, text, org, _FONT, scale, (30, 30, 30), 1, cv2.LINE_AA)


def line_chart(
    path: str | Path,
    series: dict[str, tuple[np.ndarray, np.ndarray]],
    x_range: tuple[float, float],
    y_range: tuple[float, float],
    x_label: str,
    y_label: str,
    title: str,
    size: tuple[int, int] = (720, 480),
) -> None:
    """Write a PNG line chart of named (x, y) series with axes, ticks and a legend."""
    width, height = size
    left, right, top, bottom = 70, 20, 40, 50
    img = np.full((height, width, 3), 255, np.uint8)
    plot_w, plot_h = width - left - right, height - top - bottom

    def to_px(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        px = left + (np.asarray(x) - x_range[0]) / (x_range[1] - x_range[0]) * plot_w
        py = top + plot_h - (np.asarray(y) - y_range[0]) / (y_range[1] - y_range[0]) * plot_h
        return np.stack([px, py], axis=-1).round().astype(np.int32)

    for k in range(6):
        fx, fy = k / 5, k / 5
        xv = x_range[0] + fx * (x_range[1] - x_range[0])
        yv = y_range[0] + fy * (y_range[1] - y_range[0])
        gx, gy = int(left + fx * plot_w), int(top + plot_h - fy * plot_h)
        cv2.line(img, (gx, top), (gx, top + plot_h), (230, 230, 230), 1)
        cv2.line(img, (left, gy), (left + plot_w, gy), (230, 230, 230), 1)
        _text(img, f"{xv:g}", (gx - 12, top + plot_h + 18))
        _text(img, f"{yv:g}", (8, gy + 4))
    cv2.rectangle(img, (left, top), (left + plot_w, top + plot_h), (80, 80, 80), 1)
    for index, (name, (x, y)) in enumerate(series.items()):
        colour = PALETTE[index % len(PALETTE)]
        cv2.polylines(img, [to_px(x, y)], False, colour, 2, cv2.LINE_AA)
        cv2.line(
            img, (left + 15, top + 18 + 18 * index), (left + 40, top + 18 + 18 * index), colour, 2
        )
        _text(img, name, (left + 46, top + 22 + 18 * index))
    _text(img, title, (left, 25), 0.55)
    _text(img, x_label, (left + plot_w // 2 - 60, height - 12))
    _text(img, y_label, (8, top - 8))
    codecs.write_image(path, img)


def heatmap(
    path: str | Path,
    grids: dict[str, np.ndarray],
    row_edges: Sequence[float],
    col_edges: Sequence[float],
    row_label: str,
    col_label: str,
    title: str,
    vmax: float,
    cell: int = 18,
) -> None:
    """Write side-by-side heatmaps (NaN = empty cell, grey) with a shared 0..vmax colour bar."""
    panels = []
    for name, grid in grids.items():
        rows, cols = grid.shape
        scaled = np.clip(np.nan_to_num(grid, nan=0.0) / vmax, 0, 1)
        colour = cv2.applyColorMap((scaled * 255).astype(np.uint8), cv2.COLORMAP_VIRIDIS)
        colour[np.isnan(grid)] = (200, 200, 200)
        big = cv2.resize(colour, (cols * cell, rows * cell), interpolation=cv2.INTER_NEAREST)
        panel = np.full((rows * cell + 70, cols * cell + 60, 3), 255, np.uint8)
        panel[40 : 40 + rows * cell, 50 : 50 + cols * cell] = big
        peak = f"{np.nanmax(grid):.2f}" if np.isfinite(grid).any() else "-"
        _text(panel, f"{name} (max {peak})", (50, 25))
        _text(panel, f"{row_edges[0]:g}", (5, 50))
        _text(panel, f"{row_edges[-1]:g}", (5, 40 + rows * cell))
        _text(panel, f"{col_edges[0]:g}", (40, 60 + rows * cell))
        _text(panel, f"{col_edges[-1]:g}", (30 + cols * cell, 60 + rows * cell))
        _text(panel, f"{col_label} ->", (50 + cols * cell // 2 - 30, 60 + rows * cell))
        panels.append(panel)
    height = max(p.shape[0] for p in panels)
    panels = [
        np.pad(p, ((0, height - p.shape[0]), (0, 0), (0, 0)), constant_values=255) for p in panels
    ]
    bar = np.full((height, 70, 3), 255, np.uint8)
    ramp = cv2.applyColorMap(
        np.linspace(255, 0, height - 80).astype(np.uint8)[:, None], cv2.COLORMAP_VIRIDIS
    )
    bar[40 : height - 40, 10:25] = ramp
    _text(bar, f"{vmax:g}", (28, 48))
    _text(bar, "0", (28, height - 40))
    sheet = np.concatenate([*panels, bar], axis=1)
    header = np.full((30, sheet.shape[1], 3), 255, np.uint8)
    _text(header, f"{title}; rows: {row_label}", (10, 20), 0.5)
    codecs.write_image(path, cv2.cvtColor(np.concatenate([header, sheet]), cv2.COLOR_BGR2RGB))
