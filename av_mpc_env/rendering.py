"""Rendering: highway-env's viewer plus the stop line and its traffic light.

Headless machines: ``render_mode="rgb_array"`` draws on an off-screen pygame surface, which
needs no display, so frames are drawn whatever ``SDL_VIDEODRIVER`` says; highway-env's own
viewer draws nothing under ``SDL_VIDEODRIVER=dummy`` (the usual headless setting), which gave
all-black frames and videos.
"""

from __future__ import annotations

from typing import Any

import pygame
from highway_env.envs.common.graphics import EnvViewer

from av_mpc_env.road import ScenarioRoad

RED = (220, 30, 30)
GREEN = (30, 180, 60)
WHITE = (250, 250, 250)


class ScenarioViewer(EnvViewer):
    """Draws the road and vehicles (highway-env), then the stop line across every lane and a
    traffic light beside the road, red or green with the light state, all read from the env's
    :class:`~av_mpc_env.road.ScenarioRoad`."""

    def __init__(self, env: Any, config: dict | None = None) -> None:
        super().__init__(env, config)
        # highway-env disables its viewer under SDL_VIDEODRIVER=dummy, so every rgb_array frame
        # was black; those frames are drawn on a pygame Surface (and, with offscreen_rendering
        # off, on the dummy driver's screen), which the dummy driver supports. A human-mode
        # window stays disabled: the dummy driver shows nothing.
        if env.render_mode == "rgb_array":
            self.enabled = True

    def display(self) -> None:
        super().display()
        road: ScenarioRoad = self.env.road
        s = road.stop_line
        if not self.enabled or not s.enabled:
            return
        surface = self.sim_surface
        color = RED if road.light_red else GREEN
        y_top = -road.config.lane_width_m / 2
        y_bottom = (road.config.lanes - 0.5) * road.config.lane_width_m
        x0, y0 = surface.pos2pix(s.x_m, y_top)
        _, y1 = surface.pos2pix(s.x_m, y_bottom)
        width_px = max(surface.pix(0.6), 3)
        pygame.draw.rect(surface, WHITE, (x0 - width_px, y0, 2 * width_px, y1 - y0))
        pygame.draw.rect(surface, color, (x0 - width_px // 2, y0, width_px, y1 - y0))
        lx, ly = surface.pos2pix(s.x_m + 1.5, y_top - 1.5)
        pygame.draw.circle(surface, (40, 40, 40), (lx, ly), max(surface.pix(1.2), 5))
        pygame.draw.circle(surface, color, (lx, ly), max(surface.pix(0.9), 4))
        if not self.offscreen:
            self.screen.blit(surface, (0, 0))
            pygame.display.flip()
