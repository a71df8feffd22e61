"""The game API and the games, without a device or a browser: the logic is
a pure function of the telemetry and the seed."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pygard.app import library
from pygard.app.game import Context, Edit, Staircase, polyline_edits
from pygard.app.games import GAMES
from pygard.app.games.breakout import Breakout
from pygard.app.games.maze import CORRIDOR_MM, ZONE_MM, Maze, distances, generate, solve
from pygard.app.games.reaching import Reaching
from pygard.app.games.tracing import Tracing
from pygard.app.telemetry import STATUS_FLAGS, sample
from pygard.errors import GardInvalidArgument

GRID = library.Grid(2600, 2200, 0.25)
DT = 0.01


@pytest.fixture(scope="module")
def workspace():
    return library.workspace(GRID)


@pytest.fixture(scope="module")
def rom_disc():
    """A ROM recorded as a closed path: a 130 mm-radius circle round (300, 260)."""
    a = np.linspace(0, 2 * np.pi, 400)
    return library.rom(GRID, np.column_stack([300 + 130 * np.cos(a), 260 + 130 * np.sin(a)]))


def play(game, positions, flags=None):
    """Step a game through hand positions, one telemetry set each."""
    out = []
    for i, p in enumerate(positions):
        f = STATUS_FLAGS["homed"] | (flags[i] if flags is not None else 0)
        out.append(game.step(sample(i, i * DT, 0.0, tuple(p), flags=f)))
    return out


hand_paths = st.lists(st.tuples(st.floats(-40, 40), st.floats(-40, 40)), min_size=5, max_size=60)


@settings(max_examples=10, deadline=None)
@given(name=st.sampled_from(sorted(GAMES)), wiggle=hand_paths, seed=st.integers(0, 2**16), level=st.integers(1, 10))
def test_every_game_is_deterministic_in_device_time(workspace, name, wiggle, seed, level):
    """The same telemetry and seed give the same states, scores and events."""
    runs = []
    for _ in range(2):
        g = GAMES[name](Context(GRID, workspace), level=level, seed=seed)
        s = g.setup()
        x0, y0 = s.start_mm
        pts = [(x0 + dx, y0 + dy) for dx, dy in wiggle for _ in range(5)]
        runs.append([(r.state, r.score, r.events, r.edits) for r in play(g, pts)])
    assert runs[0] == runs[1]


def test_breakout_field_is_inside_the_rom_and_the_ball_stays_in_it(rom_disc):
    g = Breakout(Context(GRID, rom_disc), level=4, seed=3)
    s = g.setup()
    x0, y0, w, h = s.view["field"]
    for x, y in ((x0, y0), (x0 + w, y0), (x0, y0 + h), (x0 + w, y0 + h)):
        assert rom_disc.mrm.permitted_at(x, y)
    rng = np.random.default_rng(0)
    res = play(g, [(x0 + w * rng.uniform(), y0 + 30) for _ in range(3000)])
    for r in res:
        if r.state["ball"] is not None:
            bx, by, br = r.state["ball"]
            assert x0 - br <= bx <= x0 + w + br and by <= y0 + h + br


def test_breakout_a_hand_that_follows_the_ball_hits_it_and_scores(workspace):
    """Moving the paddle under the ball bounces it (an outcome: success) and
    the bricks it hits score; a hand that stays away misses every ball."""
    g = Breakout(Context(GRID, workspace), level=2, seed=1, lives=3)
    g.setup()
    x, score, hits = g.paddle_x, 0, 0
    for i in range(6000):
        r = g.step(sample(i, i * DT, 0.0, (x, 100.0)))
        if r.state["ball"] is not None:
            x = r.state["ball"][0]
        score = r.score
        hits += sum(1 for e in r.events if e["kind"] == "outcome" and e["success"])
    assert hits >= 5 and score >= 50 and g.lives == 3
    lazy = Breakout(Context(GRID, workspace), level=2, seed=1, lives=2)
    lazy.setup()
    x_far = lazy.field[0]
    res = play(lazy, [(x_far, 100.0)] * 6000)
    misses = [e for r in res for e in r.events if e["kind"] == "outcome" and not e["success"]]
    assert len(misses) == 2 and res[-1].done or any(r.done for r in res)


@settings(max_examples=40, deadline=None)
@given(cols=st.integers(2, 10), rows=st.integers(2, 8), seed=st.integers(0, 2**20))
def test_maze_generator_makes_a_perfect_maze(cols, rows, seed):
    """A spanning tree of the lattice: every cell reachable, exactly one path (n - 1 links)."""
    start = (seed % cols, (seed // cols) % rows)
    links = generate(cols, rows, start, np.random.default_rng(seed))
    assert len(links) == cols * rows - 1
    for a, b in links:
        assert abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1
    assert len(distances(cols, rows, links, start)) == cols * rows


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**16), level=st.integers(1, 6))
def test_maze_level_change_as_live_edits_gives_exactly_the_next_maze(workspace, seed, level):
    """Applying the game's edits to the device's map of level n gives the map
    a fresh build of level n+1 would have (cells never closed on the agent)."""
    g = Maze(Context(GRID, workspace), level=level, seed=seed)
    s = g.setup()
    m = s.map.mrm
    goal = g.goal
    res = play(g, [g.cell_centre(*goal)])
    assert any(e["kind"] == "level" for e in res[0].events)
    for e in res[0].edits:
        e.apply(m)
    fresh = GRID.empty()
    for e in g._paint(g.links, all_cells=True):
        e.apply(fresh)
    assert np.array_equal(m.to_mask(), fresh.to_mask())
    assert g.start_cell == goal and m.permitted_at(*g.cell_centre(*goal))
    opened = [e for e in res[0].edits if e.permitted]
    closed = [e for e in res[0].edits if not e.permitted]
    assert res[0].edits == opened + closed  # paint first, then erase


def test_maze_is_inside_the_rom_with_walls_thicker_than_two_zones(rom_disc):
    g = Maze(Context(GRID, rom_disc), level=10, seed=5)
    s = g.setup()
    assert s.zone_mm == ZONE_MM and s.mode == "aan_soft"
    mask = s.map.mrm.to_mask()
    ys, xs = np.nonzero(mask)
    res = GRID.res_mm
    # every corridor cell, grown by the spring zone, is inside the ROM
    for x, y in ((xs.min(), ys.min()), (xs.max(), ys.max()), (xs.min(), ys.max()), (xs.max(), ys.min())):
        assert rom_disc.mrm.permitted_at((x + 0.5) * res - ZONE_MM, (y + 0.5) * res - ZONE_MM) or \
            rom_disc.mrm.permitted_at((x + 0.5) * res, (y + 0.5) * res)
    assert g.distance_outside(*g.cell_centre(0, 0)) == 0
    # two corridors side by side without a link: the wall between is more than 2 zones
    assert g.cell_rect(1, 0)[0] - g.cell_rect(0, 0)[2] > 2 * ZONE_MM


def test_maze_following_the_solution_completes_each_level(workspace):
    g = Maze(Context(GRID, workspace), level=1, seed=2, max_levels=2)
    g.setup()
    done_levels = 0
    for _ in range(2):
        cells = solve(g.links, g.start_cell, g.goal)
        assert cells[0] == g.start_cell and cells[-1] == g.goal
        pts = []
        for a, b in zip(cells, cells[1:]):
            (ax, ay), (bx, by) = g.cell_centre(*a), g.cell_centre(*b)
            pts += [(ax + (bx - ax) * u, ay + (by - ay) * u) for u in np.linspace(0, 1, 10)]
        res = play(g, pts)
        assert max(r.state["max_breach_mm"] for r in res) == 0.0  # the path stays in the corridors
        done_levels = res[-1].state["levels_done"]
    assert done_levels == 2 and res[-1].done and res[-1].score >= 200


def test_reaching_targets_are_inside_the_rom_and_a_good_reach_scores(rom_disc):
    g = Reaching(Context(GRID, rom_disc), level=5, seed=4, targets=8)
    s = g.setup()
    r = g.target_r
    for tx, ty in g.targets:
        for a in np.linspace(0, 2 * np.pi, 16, endpoint=False):
            assert rom_disc.mrm.permitted_at(tx + r * math.cos(a), ty + r * math.sin(a))
    # a hand that goes straight to whatever is shown and holds it
    pos, i, sent = s.start_mm, 0, []
    while True:
        res = g.step(sample(i, i * DT, 0.0, pos))
        if res.target_mm is not None:
            sent.append(res.target_mm)
        pos = tuple(res.state["goal"])
        i += 1
        if res.done or i > 20000:
            break
    assert res.done and res.score == 8 and all(x["success"] for x in g.results)
    assert len(sent) == 1 + 2 * 8  # the centre, then each target and the centre again, sent to the device
    # a hand that never moves fails every reach by the time limit
    lazy = Reaching(Context(GRID, rom_disc), level=10, seed=4, targets=2)
    s2 = lazy.setup()
    res = play(lazy, [s2.start_mm] * 100 + [(s2.start_mm[0] + 1, s2.start_mm[1])] * 2000)
    outcomes = [e for r in res for e in r.events if e["kind"] == "outcome"]
    assert len(outcomes) == 2 and not any(e["success"] for e in outcomes)


@pytest.mark.parametrize("mode", Tracing.modes)
def test_tracing_along_the_path_completes_it(workspace, mode):
    traj = library.bundled(GRID, "hand_line", 4.0)
    g = Tracing(Context(GRID, workspace, path=traj), level=3, mode=mode)
    s = g.setup()
    assert s.mode == mode and s.start_mm == tuple(map(float, traj.path_mm[0]))
    progress = []
    res = play(g, list(traj.path_mm[::3]) + [traj.path_mm[-1]] * 5)
    progress = [r.state["progress_mm"] for r in res if not r.done]
    assert all(b >= a for a, b in zip(progress, progress[1:]))
    assert res[-1].done and res[-1].state["done_fraction"] == 1.0 and res[-1].state["mean_error_mm"] < 0.5
    # standing still at the start does not progress
    g2 = Tracing(Context(GRID, workspace, path=traj), level=3, mode=mode)
    g2.setup()
    assert not any(r.done for r in play(g2, [traj.path_mm[0]] * 200))



@pytest.mark.parametrize("level", [1, 6, pytest.param(10, marks=pytest.mark.xfail(strict=True, reason=(
    "level 10's guide spring (0.2 N/mm, 20 mm lead) pulls across the L's corner in its 2 mm band: its part along "
    "the wall is less than the virtual friction, the handle stops at the corner and the point waits "
    "(docs/algorithms.md, 'Corners')")))])
def test_guided_tracing_ends_with_nobodys_hand_on_the_handle(workspace, level):
    """The game's own guided set-up on the core in closed loop (the plant
    model, no hand): the leading point takes the handle along a drawn L and
    the game counts it done at every level. A level-6 trace stopped 2.5 mm
    short of the end: the handle trails the point by the guide spring's
    stretch against the game's virtual friction and damping, and the point
    turns back at an open path's end; the end now allows for that lag."""
    from pygard.core import ControlParams, Controller, Plant

    pts = np.array([(280.0, 260.0), (380.0, 260.0), (380.0, 330.0)])
    dense = np.vstack([np.linspace(a, b, 50, endpoint=False) for a, b in zip(pts, pts[1:])] + [pts[-1:]])
    traj = library.trajectory(GRID, dense, 6.0)
    g = Tracing(Context(GRID, workspace, path=traj), level=level, mode="guided")
    s = g.setup()
    p = dict(s.params)
    direction = (p.pop("path_dir_x"), p.pop("path_dir_y"))
    c = Controller(s.map.mrm, ControlParams(path_dir=direction, **p))
    c.set_mode("guided", s.start_mm)
    pos, vel, res = s.start_mm, (0.0, 0.0), None
    for k in range(6000):                          # 60 s of device time, a telemetry set per 10 ms
        tr = c.run(10, 0.001, pos, Plant(), start_vel_mm_s=vel)
        pos, vel = tuple(map(float, tr.pos_mm[-1])), tuple(map(float, tr.vel_mm_s[-1]))
        res = g.step(sample(k, k * DT, 0.0, pos, state="running", mode="guided"))
        if res.done:
            break
    assert res.done and res.state["laps"] == 1 and res.state["done_fraction"] >= 0.97, res.state
    assert math.dist(pos, pts[-1]) <= g.end_mm + 1.0

def test_staircase_moves_one_level_on_the_success_rate():
    s = Staircase(window=4, up=0.75, down=0.25)
    assert [s.feed(True, 3) for _ in range(3)] == [None] * 3
    assert s.feed(True, 3) == {"kind": "adapt", "from": 3, "to": 4, "success_rate": 1.0, "window": 4}
    for _ in range(3):
        s.feed(False, 4)
    assert s.feed(False, 4)["to"] == 3
    for _ in range(4):
        r = s.feed(True, 10)
    assert r is None  # already at the top
    with pytest.raises(GardInvalidArgument):
        Staircase(window=1)


def test_games_refuse_bad_options_and_levels(workspace):
    ctx = Context(GRID, workspace)
    for bad in ({"level": 0}, {"level": 11}, {"level": 2.5}, {"mode": "powered"}, {"speed": 3},
                {"lives": "many"}):
        with pytest.raises(GardInvalidArgument):
            Breakout(ctx, **bad)
    tiny = library.rom(GRID, [(100, 100), (110, 100), (110, 110), (100, 110)])
    for cls in (Breakout, Maze, Reaching):
        with pytest.raises(GardInvalidArgument, match="ROM"):
            cls(Context(GRID, tiny)).setup()


def test_polyline_edits_split_long_strokes_without_gaps():
    pts = [(float(i), 0.0) for i in range(150)]
    edits = polyline_edits(pts, 4.0)
    assert all(len(e.points) <= 64 for e in edits)
    assert [e.points[0] for e in edits[1:]] == [e.points[-1] for e in edits[:-1]]
    covered = [p for e in edits for p in e.points]
    assert set(covered) == set(pts)
    m = GRID.empty()
    for e in edits:
        e.apply(m)
    direct = GRID.empty()
    direct.polyline(np.array(pts, dtype=np.float32), 4.0)
    assert np.array_equal(m.to_mask(), direct.to_mask())
    with pytest.raises(GardInvalidArgument):
        Edit("star", True).apply(m)


@settings(max_examples=20, deadline=None)
@given(cx=st.floats(150, 500), cy=st.floats(150, 400), r=st.floats(40, 140),
       squash=st.floats(0.5, 1.0))
def test_the_inscribed_disc_is_inside_the_rom_and_nearly_as_large_as_it(cx, cy, r, squash):
    """An elliptical ROM (semi-axes r and squash * r, closed path): the disc
    games place their targets in lies wholly inside the map (every map cell
    under it permitted), and it is within two coarse cells of the ellipse's
    own largest disc (its minor semi-axis), not the largest square's 1/sqrt(2)."""
    from pygard.app.placement import PITCH_MM, Placement

    a = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    grid = library.Grid(1300, 1100, 0.5)   # the workspace at 0.5 mm: a quarter of the device's cells
    rom = library.rom(grid, np.column_stack([cx + r * np.cos(a), cy + squash * r * np.sin(a)]))
    (x, y), radius = Placement(rom.mrm).inscribed_circle()
    mask, res = rom.mrm.to_mask(), grid.res_mm
    rows, cols = np.indices(mask.shape)
    under = (((cols + 0.5) * res - x) ** 2 + ((rows + 0.5) * res - y) ** 2) <= radius ** 2
    assert under.any() and mask[under].all(), "the disc reaches outside the ROM"
    assert radius >= squash * r - 2 * PITCH_MM - 1.0, (radius, squash * r)
