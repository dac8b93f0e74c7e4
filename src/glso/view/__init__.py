"""Looking at designs: a design's gait recorded as poses (``gait``) and played in the browser (``web``).

``glso view`` computes or replays a gait (``glso.view.gait``) and serves it on localhost with MuJoCo's
own web viewer (``glso.view.web``, the ``mujoco.studio`` package of MuJoCo >= 4.1), which draws the
model (robot and terrain) in the browser with WebGL.
"""
