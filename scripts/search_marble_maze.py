#!/usr/bin/env python
"""Reconstruct and verify the 9x9 marble maze of Leffler, Littman & Edmunds (AAAI 2007), Figure 3.

The figure is only an image, so we rebuilt a layout that matches every number the paper
gives: 9 x 9 cells, all of them states; 69 regular cells (the start among them), 11 pits
and 1 goal; the start in the upper-right corner (0, 8); the regular cells fall into many of
the 16 wall-pattern types (>= 8; this layout uses 14); and the optimal policy for step
reward -0.001 (paid on every step, the last included), pit -1, goal +1, gamma = 1 takes
about 453 steps on average (+/- 2%) and never falls into a pit.

This script is standalone (numpy only; it does not import ramrl).

Why the first reconstruction was rejected
-----------------------------------------
The first layout met all of those numbers, but it got them from pit-lined corridors that
the optimal policy crossed by pushing INTO A WALL away from the pit and drifting only by
the 10% slips (a symmetric random walk, ~5 L^2 steps for L cells). That contradicts the
paper twice:
* the text: "the optimal choice when next to a pit is to attempt to move directly away
  from it. While this choice may lead the agent farther away from the goal, there is also
  a 10% chance that the agent will move in the desired direction and zero probability of
  falling into the pit." Moving away must really move the agent (the away side is open),
  away from the goal; the agent then comes back. So the long expected time comes from
  back-and-forth, not from pushing into walls;
* the learning curves (Figure 4: RAM-Rmax and Rmax, M = 5, reach the optimal slope in all
  10 experiments). With M = 5 samples of "push into the wall", (0.8)^5 = 33% of the time no
  slip is seen (59% no slip in the forward direction): the learner believes pushing is
  useless, and since pushing into a wall is useful nowhere else it never tries it again
  and locks into a risky policy. Measured with the real agents: RAM-Rmax reached V* in
  1 of 4 seeds, Rmax in 0 of 4.
It also had a wall pattern used by a single cell (an all-open cell), a lure that costs
exploration.

Requirements checked (all exact; `check()`)
-------------------------------------------
Static: size, cell counts, start, reachability, expected steps 453 +/- 2%, P(pit) = 0 under
the optimal policy from EVERY regular cell, >= 8 wall patterns, no open 2x2 room. New:
* open-away: of the expected visits (from the start, under the optimal policy) to regular
  cells next to a pit, at most 10% are at cells whose optimal move pushes into a wall
  (`push_into_wall_share`; the shipped layout: 0);
* no wall pattern occurs in a single regular cell;
* type coverage for RAM-Rmax (`uncovered_pairs`): call a visited cell "slip-critical" if
  its optimal move's intended successor does not have a smaller expected time-to-go (the
  move makes progress only through slips, e.g. "step away from the pit into a side pocket
  and come back"). A learner that saw no slip for that (wall pattern, action) pair would
  think the move useless. Every (pattern, action) pair used at a slip-critical cell must
  also be the optimal, progressing move at some non-critical cell visited >= 0.5 times
  per episode, so RAM-Rmax keeps sampling the pair on its way and corrects the belief.
Learnability with the real agents is a sanity property, not a tuning target: it is not
computed here (it needs ramrl); see "Learnability" below.

How the shipped layout was made (`--search`, deterministic)
----------------------------------------------------------
1. A hand-designed skeleton (`skeleton()`), 813.88 expected steps: the route goes west
   along the top row, down the left edge, east along row 4, down the right edge and west
   along row 7 to the goal at the bottom left. Rows 4 and 7 are slaloms: their cells have a
   hole on one side (rows 3/5 and 6/8, alternately) and on the other side an open pocket
   (the away direction is open: the agent steps away from the hole into the pocket, comes
   back, and advances only by the 10% slips). The other cells are short dead-end pockets
   hung off the route for wall variety.
2. A randomised best-improvement local search (`search()`, seed 7): each round scores every
   single edit (toggle one inner wall, move a pit or the goal to a neighbouring regular
   cell), keeps only layouts meeting the static requirements, and applies one of the three
   best edits (chosen by the seeded generator) under the score
       100 * (uncovered pairs) + 1000 * (push-into-wall share) + 50 * (single-cell
       patterns) + max(0, |steps - 453| - 1).
   From the skeleton it took 13 edits to reach score 0 (453.33 steps). The search opened
   the left-column entry so the route now enters the row-4 slalom through the pocket (3,2)
   and made the all-open slalom cells ("none") also the cells where the route turns, so the
   pairs (none, N) and (none, S) used to step away from a hole are also used to travel.
   `--search --seed N` tries other seeds (most seeds end in a local minimum short of 453).

Learnability (real ramrl agents, M = 5; pass = greedy policy, evaluated exactly on the
true model, within 1% of V*(start))
---------------------------------------------------------------------------------------
Measured once on the final layout (the harness is not part of this script), 500 runs:
* RAM-Rmax: 5 of 6 seeds reach V* (greedy exact, from run 10-30 on and staying there);
  seed 0 ends at 0.5371 vs V* 0.5467 (1.8% short). The first layout, same harness:
  0 of 4 (final values -0.50, -0.22, -0.11, -0.11).
* Rmax: 0 of 4 (final values 0.28, -0.17, -0.18, 0.14); the first layout: 0 of 4 too.
  This is structural, not a flaw of this layout: Rmax counts per (state, action), so every
  slip-critical cell (8 here, printed by the verification) is a separate chance to lock
  in (a forward slip is missed in M = 5 samples with probability 0.9^5 = 59%), and no
  layout found meets 453 steps without such cells: requiring zero slip-critical cells the
  same search ends near 30-40 expected steps (away-moves that make real progress cannot
  be slow). Rmax matching Figure 4 therefore likely depends on something this
  reconstruction does not capture (or on the agent), not on the maze alone.

Numbers are exact: value-iteration warm-up, then policy iteration to a fixed point (checked
by the Bellman residual), then linear solves (I - P_pi) T = 1, (I - P_pi) q = p_pit and
(I - P_pi)^T x = e_start (expected visits) over the non-terminal states.

Usage
-----
    python scripts/search_marble_maze.py                 # verify the shipped layout, print stats
    python scripts/search_marble_maze.py --file F.txt    # verify another layout file
    python scripts/search_marble_maze.py --search        # re-derive the shipped layout (seed 7)
    python scripts/search_marble_maze.py --search --seed 3 [--out F.txt]   # other seeds
The verification exits with status 1 if any requirement fails.
"""
import argparse
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
SHIPPED = os.path.join(HERE, os.pardir, 'src', 'ramrl', 'envs', 'layouts', 'marble_maze.txt')

TARGET_STEPS = 453.0
STEPS_TOL = 0.02            # the paper's "approximately": +/- 2%
MAX_PUSH_SHARE = 0.1       # pit-adjacent visits pushing into a wall, at most
SEARCH_SEED = 7
ORDER = 'NESW'
DR = np.array([-1, 0, 1, 0])
DC = np.array([0, 1, 0, -1])
PERP = {0: (3, 1), 1: (0, 2), 2: (1, 3), 3: (2, 0)}   # action -> (left, right) slip directions

HEADER = """\
# The 9x9 marble maze of Leffler, Littman & Edmunds (AAAI 2007), Figure 3, reconstructed.
# Slalom corridors between holes: next to a hole the optimal move steps away from it into
# an open pocket (never into a wall); ~453 expected steps, never into a pit.
# Derived by scripts/search_marble_maze.py --search (hand skeleton + exact local search).
name: marble-maze
step_reward: -0.001
pit_reward: -1
goal_reward: 1
slip: 0.1
"""
# ----------------------------------------------------------------------------- layout
class Maze:
    """cells[r][c] in '.SGO#'; hw[r, c]: wall between (r,c) and (r,c+1); vw[r, c]: wall
    between (r,c) and (r+1,c). The outer border is always walled."""

    def __init__(self, cells, hw, vw, header=None):
        self.cells = [list(row) for row in cells]
        self.R, self.C = len(self.cells), len(self.cells[0])
        self.hw = np.array(hw, bool).reshape(self.R, self.C - 1)
        self.vw = np.array(vw, bool).reshape(self.R - 1, self.C)
        self.header = dict(header or {})

    def copy(self):
        return Maze(self.cells, self.hw.copy(), self.vw.copy(), self.header)

    def walls(self, r, c):
        """(N, E, S, W) walls of cell (r, c)."""
        return (r == 0 or bool(self.vw[r - 1, c]),
                c == self.C - 1 or bool(self.hw[r, c]),
                r == self.R - 1 or bool(self.vw[r, c]),
                c == 0 or bool(self.hw[r, c - 1]))

    def find(self, ch):
        return [(r, c) for r in range(self.R) for c in range(self.C) if self.cells[r][c] == ch]


def parse(text):
    header, grid, started = {}, [], False
    for line in text.splitlines():
        s = line.strip()
        if not started:
            if s == '' or s.startswith('#'):
                continue
            if s.startswith('+'):
                started = True
            else:
                key, sep, val = s.partition(':')
                if not sep:
                    raise ValueError(f'bad header line: {line!r}')
                header[key.strip()] = val.strip()
                continue
        if s == '':
            continue
        grid.append(line.rstrip())
    if len(grid) % 2 != 1 or len(grid[0]) % 2 != 1:
        raise ValueError('grid must have odd numbers of lines and columns')
    R, C = (len(grid) - 1) // 2, (len(grid[0]) - 1) // 2
    for i, line in enumerate(grid):
        if len(line) != 2 * C + 1:
            raise ValueError(f'grid line {i} has length {len(line)}, expected {2 * C + 1}')
        for j in range(0, 2 * C + 1, 2):
            if i % 2 == 0 and line[j] != '+':
                raise ValueError(f'corner ({i},{j}) is not +')
    for c in range(C):
        if grid[0][2 * c + 1] != '-' or grid[-1][2 * c + 1] != '-':
            raise ValueError('outer border must be walls')
    for r in range(R):
        if grid[2 * r + 1][0] != '|' or grid[2 * r + 1][-1] != '|':
            raise ValueError('outer border must be walls')
    cells = [[grid[2 * r + 1][2 * c + 1] for c in range(C)] for r in range(R)]
    for row in cells:
        for ch in row:
            if ch not in '.SGO#':
                raise ValueError(f'bad cell character {ch!r}')
    hw = [[grid[2 * r + 1][2 * c + 2] == '|' for c in range(C - 1)] for r in range(R)]
    vw = [[grid[2 * r + 2][2 * c + 1] == '-' for c in range(C)] for r in range(R - 1)]
    return Maze(cells, hw, vw, header)


def render(m):
    out = ['+' + '-+' * m.C]
    for r in range(m.R):
        line = '|'
        for c in range(m.C):
            line += m.cells[r][c] + ('|' if c == m.C - 1 or m.hw[r, c] else ' ')
        out.append(line)
        line = '+'
        for c in range(m.C):
            line += ('-' if r == m.R - 1 or m.vw[r, c] else ' ') + '+'
        out.append(line)
    return '\n'.join(out) + '\n'


# ----------------------------------------------------------------------------- model
def transitions(m):
    """nxt[s, d]: cell reached by moving in direction d from s (s itself if a wall blocks)."""
    n = m.R * m.C
    nxt = np.zeros((n, 4), int)
    for r in range(m.R):
        for c in range(m.C):
            s = r * m.C + c
            for d, blocked in enumerate(m.walls(r, c)):
                nxt[s, d] = s if blocked else (r + DR[d]) * m.C + c + DC[d]
    kind = np.array([ch for row in m.cells for ch in row])
    return nxt, kind


def unreachable(m):
    """Regular cells from which no path through regular cells leads to the goal."""
    nxt, kind = transitions(m)
    seen = {i for i in range(len(kind)) if kind[i] == 'G'}
    stack = list(seen)
    while stack:
        s = stack.pop()
        for d in range(4):
            t = nxt[s, d]
            if t != s and t not in seen and kind[t] in '.S':
                seen.add(t)
                stack.append(t)
    return [(i // m.C, i % m.C) for i in range(len(kind)) if kind[i] in '.S' and i not in seen]


def solve(m, step=-0.001, pit=-1.0, goal=1.0, slip=0.1, warm=300):
    """Optimal policy by value-iteration warm-up + policy iteration (gamma = 1).

    Returns a dict with V (values of all cells, 0 at terminals), pol, and for the
    non-terminal cells nt: T (expected steps to termination) and q (probability of ever
    entering a pit), plus the Bellman residual of V."""
    nxt, kind = transitions(m)
    n = len(kind)
    term = (kind == 'O') | (kind == 'G') | (kind == '#')
    enter = step + np.where(kind == 'O', pit, np.where(kind == 'G', goal, 0.0))
    outs = [((a, PERP[a][0], PERP[a][1]), (1 - 2 * slip, slip, slip)) for a in range(4)]

    def qvals(V):
        Q = np.zeros((n, 4))
        for a, (ds, ps) in enumerate(outs):
            for d, p in zip(ds, ps, strict=False):
                t = nxt[:, d]
                Q[:, a] += p * (enter[t] + V[t])
        return Q

    def vi(V, sweeps):
        for _ in range(sweeps):
            V = qvals(V).max(1)
            V[term] = 0.0
        return V

    nt = np.where(~term)[0]
    idx = -np.ones(n, int)
    idx[nt] = np.arange(len(nt))

    def system(pol):
        k = len(nt)
        P, r, ppit = np.zeros((k, k)), np.zeros(k), np.zeros(k)
        for i, s in enumerate(nt):
            ds, ps = outs[pol[s]]
            for d, p in zip(ds, ps, strict=False):
                t = nxt[s, d]
                r[i] += p * enter[t]
                if term[t]:
                    ppit[i] += p if kind[t] == 'O' else 0.0
                else:
                    P[i, idx[t]] += p
        return np.eye(k) - P, r, ppit

    V = vi(np.zeros(n), warm)
    pol = qvals(V).argmax(1)
    for _ in range(1000):
        A, r, _ = system(pol)
        if np.linalg.cond(A) > 1e12:        # improper policy (cannot happen after a long warm-up)
            V = vi(V, 10 * warm)
            pol = qvals(V).argmax(1)
            continue
        V = np.zeros(n)
        V[nt] = np.linalg.solve(A, r)
        Q = qvals(V)
        cur = Q[np.arange(n), pol]
        new = np.where(Q.max(1) > cur + 1e-12, Q.argmax(1), pol)
        if np.array_equal(new[nt], pol[nt]):
            break
        pol = new
    else:
        raise RuntimeError('policy iteration did not converge')
    A, r, ppit = system(pol)
    T = np.linalg.solve(A, np.ones(len(nt)))
    q = np.linalg.solve(A, ppit)
    resid = np.abs(qvals(V).max(1) - V)[nt].max()
    return dict(V=V, pol=pol, nt=nt, idx=idx, T=T, q=q, kind=kind, residual=resid)


def wall_patterns(m):
    pats = {}
    for r, c in m.find('.') + m.find('S'):
        key = ''.join(ch for ch, w in zip(ORDER, m.walls(r, c), strict=False) if w) or 'none'
        pats[key] = pats.get(key, 0) + 1
    return pats


def has_open_room(m):
    """True if some 2x2 block of regular cells has no wall inside it."""
    for r in range(m.R - 1):
        for c in range(m.C - 1):
            block = m.cells[r][c] + m.cells[r][c + 1] + m.cells[r + 1][c] + m.cells[r + 1][c + 1]
            inner = m.hw[r, c] or m.hw[r + 1, c] or m.vw[r, c] or m.vw[r, c + 1]
            if all(ch in '.S' for ch in block) and not inner:
                return True
    return False


def evaluate(m, **kw):
    sol = solve(m, **kw)
    (s0,) = [r * m.C + c for r, c in m.find('S')]
    i0 = sol['idx'][s0]
    return dict(steps=float(sol['T'][i0]), pit=float(sol['q'][i0]), V=float(sol['V'][s0]),
                max_pit=float(sol['q'].max()), pats=wall_patterns(m), sol=sol)


def rewards(m):
    h = m.header
    return dict(step=float(h.get('step_reward', -0.001)), pit=float(h.get('pit_reward', -1)),
                goal=float(h.get('goal_reward', 1)), slip=float(h.get('slip', 0.1)))


def policy_picture(m, sol):
    arrows = '^>v<'
    return '\n'.join(''.join(arrows[sol['pol'][r * m.C + c]] if m.cells[r][c] in '.S'
                             else m.cells[r][c] for c in range(m.C)) for r in range(m.R))


# ----------------------------------------------------------------------------- dynamics
def occupancy(m, sol):
    """Expected visits to each non-terminal cell per episode from the start (optimal policy)."""
    nxt, kind = transitions(m)
    nt, idx = sol['nt'], sol['idx']
    k = len(nt)
    P = np.zeros((k, k))
    term = np.isin(kind, list('OG#'))
    for i, s in enumerate(nt):
        a = sol['pol'][s]
        for d, p in zip((a, PERP[a][0], PERP[a][1]), (0.8, 0.1, 0.1), strict=False):
            t = nxt[s, d]
            if not term[t]:
                P[i, idx[t]] += p
    (s0,) = [r * m.C + c for r, c in m.find('S')]
    e = np.zeros(k)
    e[idx[s0]] = 1.0
    return np.linalg.solve((np.eye(k) - P).T, e)


def push_into_wall_share(m, sol):
    """Share of the expected visits to pit-adjacent regular cells spent pushing into a wall."""
    nxt, kind = transitions(m)
    occ = occupancy(m, sol)
    wall = tot = 0.0
    for i, s in enumerate(sol['nt']):
        if occ[i] < 1e-9 or not any(kind[nxt[s, d]] == 'O' for d in range(4)):
            continue
        tot += occ[i]
        if nxt[s, sol['pol'][s]] == s:
            wall += occ[i]
    return wall / tot if tot > 0 else 0.0


def pattern_of(m, s):
    r, c = divmod(s, m.C)
    return ''.join(ch for ch, w in zip(ORDER, m.walls(r, c), strict=False) if w) or 'none'


def uncovered_pairs(m, sol, min_occ=0.5):
    """(pattern, action) pairs used at slip-critical visited cells but never as the optimal,
    progressing move at a non-critical cell visited >= min_occ times; also the critical set."""
    nxt, kind = transitions(m)
    occ = occupancy(m, sol)
    T = np.zeros(len(kind))
    T[sol['nt']] = sol['T']
    crit, travel = set(), set()
    for i, s in enumerate(sol['nt']):
        if occ[i] < 1e-6:
            continue
        a = sol['pol'][s]
        t = nxt[s, a]
        key = (pattern_of(m, s), ORDER[a])
        if kind[t] in '.S' and T[t] >= T[s] - 1e-9:
            crit.add(key)
        elif occ[i] >= min_occ:
            travel.add(key)
    return crit - travel, crit


def critical_cells(m, sol):
    """Visited cells whose optimal move progresses only through slips (a risk per cell for Rmax)."""
    nxt, kind = transitions(m)
    occ = occupancy(m, sol)
    T = np.zeros(len(kind))
    T[sol['nt']] = sol['T']
    out = []
    for i, s in enumerate(sol['nt']):
        t = nxt[s, sol['pol'][s]]
        if occ[i] >= 1e-6 and kind[t] in '.S' and T[t] >= T[s] - 1e-9:
            out.append(divmod(int(s), m.C))
    return out


# ----------------------------------------------------------------------------- checks
def check(m, verbose=True):
    """Check the paper's requirements; print the statistics; return True if all hold."""
    counts = {ch: sum(row.count(ch) for row in m.cells) for ch in '.SGO#'}
    ok = True

    def req(cond, msg):
        nonlocal ok
        ok &= bool(cond)
        if verbose:
            print('  [{}] {}'.format('ok' if cond else 'FAIL', msg))

    if verbose:
        print(render(m), end='')
    req((m.R, m.C) == (9, 9), f'size {m.R} x {m.C} (9 x 9)')
    req(counts['.'] + counts['S'] == 69 and counts['S'] == 1,
        f"regular cells {counts['.'] + counts['S']} (69, start included)")
    req(counts['O'] == 11, f"pits {counts['O']} (11)")
    req(counts['G'] == 1, f"goals {counts['G']} (1)")
    req(counts['#'] == 0, f"blocked cells {counts['#']} (0)")
    req(m.find('S') == [(0, m.C - 1)], f"start at {m.find('S')} (upper-right corner (0, 8))")
    bad = unreachable(m)
    req(not bad, 'every regular cell can reach the goal' + (f': not {bad}' if bad else ''))
    if bad:
        return False
    ev = evaluate(m, **rewards(m))
    sol = ev['sol']
    lo, hi = TARGET_STEPS * (1 - STEPS_TOL), TARGET_STEPS * (1 + STEPS_TOL)
    req(sol['residual'] < 1e-9, f"optimal policy solved exactly (residual {sol['residual']:.1e})")
    req(lo <= ev['steps'] <= hi, 'optimal expected steps from start {:.4f} (453 +/- 2%: '
        '[{:.2f}, {:.2f}])'.format(ev['steps'], lo, hi))
    req(ev['max_pit'] < 1e-12,
        f"P(ever enter a pit | optimal), max over regular cells = {ev['max_pit']:.3g} (0)")
    req(len(ev['pats']) >= 8,
        f"distinct wall patterns of regular cells: {len(ev['pats'])} of 16 (>= 8)")
    single = sorted(k for k, v in ev['pats'].items() if v == 1)
    req(not single, 'no wall pattern in a single cell' + (f': {single}' if single else ''))
    req(not has_open_room(m), 'no open 2x2 room')
    share = push_into_wall_share(m, sol)
    req(share <= MAX_PUSH_SHARE, f'pit-adjacent visits pushing into a wall: {100 * share:.1f}% '
        f'(<= {100 * MAX_PUSH_SHARE:.0f}%)')
    unc, crit = uncovered_pairs(m, sol)
    req(not unc, f'slip-critical (pattern, action) pairs {sorted(crit)} all also used to travel'
        + (f': not {sorted(unc)}' if unc else ''))
    if verbose:
        print(f"  V*(start) = {ev['V']:.6f}   (1 - 0.001 * steps = {1 - 0.001 * ev['steps']:.6f})")
        print(f"  P(pit | start) = {ev['pit']:.3g}; "
              f"max expected steps over regular cells = {sol['T'].max():.2f}")
        pats = sorted(ev['pats'].items(), key=lambda kv: (len(kv[0]), kv[0]))
        print('  wall patterns (walled sides: count):', ', '.join(f'{k}: {v}' for k, v in pats))
        print('  slip-critical visited cells (Rmax must see a forward slip in each):',
              critical_cells(m, sol))
        print('optimal policy (^ > v < ; O pit, G goal):')
        print(policy_picture(m, sol))
    return ok


# ----------------------------------------------------------------------------- design
def skeleton():
    """The hand-designed starting layout (813.88 expected steps): two slaloms (rows 4, 7)."""
    R = C = 9
    cells = [['.'] * C for _ in range(R)]
    cells[0][8], cells[8][0] = 'S', 'G'
    up4, dn4 = [(3, 1), (3, 3), (3, 5), (3, 7)], [(5, 2), (5, 4), (5, 6)]
    dn7, up7 = [(8, 3), (8, 5)], [(6, 4), (6, 6)]
    for r, c in up4 + dn4 + dn7 + up7:
        cells[r][c] = 'O'
    hw = np.ones((R, C - 1), bool)
    vw = np.ones((R - 1, C), bool)

    def path(*pts):
        for a, b in zip(pts, pts[1:], strict=False):
            (r1, c1), (r2, c2) = sorted([a, b])
            if r1 == r2 and c2 == c1 + 1:
                hw[r1, c1] = False
            elif c1 == c2 and r2 == r1 + 1:
                vw[r1, c1] = False
            else:
                raise ValueError((a, b))

    # the route: top row west, left edge down, row 4 east, right edge down, row 7 west
    path(*[(0, c) for c in range(8, -1, -1)], (1, 0), (2, 0), (3, 0), (4, 0))
    path(*[(4, c) for c in range(9)], (5, 8), (6, 8), (7, 8))
    path(*[(7, c) for c in range(8, -1, -1)], (8, 0))
    for r, c in up4 + dn4:           # each hole and, opposite it, an open pocket
        path((r, c), (4, c))
        path((8 - r, c), (4, c))
    for r, c in dn7 + up7:
        path((r, c), (7, c))
        path((14 - r, c), (7, c))
    # dead-end pockets hung off the route
    path((0, 2), (1, 2), (1, 1), (2, 1), (2, 2), (2, 3))
    path((0, 4), (1, 4), (1, 3))
    path((1, 4), (2, 4), (2, 5))
    path((0, 6), (1, 6), (1, 5))
    path((1, 6), (2, 6), (2, 7))
    path((0, 7), (1, 7), (1, 8), (2, 8))
    path((4, 8), (3, 8))
    path((7, 1), (6, 1), (6, 0), (5, 0))
    path((6, 1), (6, 2))
    path((7, 2), (8, 2), (8, 1))
    path((7, 7), (8, 7), (8, 8))
    path((6, 8), (6, 7))
    return Maze(cells, hw, vw, parse(HEADER + render(Maze(cells, hw, vw))).header)


def edits(m):
    """All single edits: toggle one inner wall; move the goal or a pit to a neighbouring
    regular cell."""
    out = [('h', idx) for idx in np.ndindex(m.hw.shape)]
    out += [('v', idx) for idx in np.ndindex(m.vw.shape)]
    (g,) = m.find('G')
    for d in range(4):
        r, c = g[0] + DR[d], g[1] + DC[d]
        if 0 <= r < m.R and 0 <= c < m.C and m.cells[r][c] == '.':
            out.append(('g', (int(r), int(c))))
    for r, c in m.find('O'):
        for d in range(4):
            rr, cc = r + DR[d], c + DC[d]
            if 0 <= rr < m.R and 0 <= cc < m.C and m.cells[rr][cc] == '.':
                out.append(('p', (r, c, int(rr), int(cc))))
    return out


def apply_edit(m, e):
    m = m.copy()
    kind, idx = e
    if kind == 'h':
        m.hw[idx] = not m.hw[idx]
    elif kind == 'v':
        m.vw[idx] = not m.vw[idx]
    elif kind == 'g':
        (g,) = m.find('G')
        m.cells[g[0]][g[1]], m.cells[idx[0]][idx[1]] = '.', 'G'
    else:
        r, c, rr, cc = idx
        m.cells[r][c], m.cells[rr][cc] = '.', 'O'
    return m


def describe(e, m):
    kind, idx = e
    if kind == 'g':
        return f'move goal to {idx}'
    if kind == 'p':
        return 'move pit ({},{}) to ({},{})'.format(*idx)
    r, c = idx
    other = (r, c + 1) if kind == 'h' else (r + 1, c)
    arr = m.hw if kind == 'h' else m.vw
    verb = 'open' if arr[idx] else 'close'
    return f'{verb} wall ({r},{c})-({other[0]},{other[1]})'


def score(m, kw):
    """(score, steps) if m meets the static requirements, else None (see the docstring)."""
    if unreachable(m) or has_open_room(m):
        return None
    pats = wall_patterns(m)
    if len(pats) < 8:
        return None
    try:
        ev = evaluate(m, **kw)
    except (np.linalg.LinAlgError, RuntimeError):
        return None
    if ev['max_pit'] > 1e-12:
        return None
    unc, _ = uncovered_pairs(m, ev['sol'])
    single = sum(1 for v in pats.values() if v == 1)
    dev = max(0.0, abs(ev['steps'] - TARGET_STEPS) - 1.0)
    return (100 * len(unc) + 1000 * push_into_wall_share(m, ev['sol']) + 50 * single + dev,
            ev['steps'])


def search(seed=SEARCH_SEED, rounds=80, verbose=True):
    """Local search from skeleton(): each round applies one of the three best improving
    single edits, chosen by a generator seeded with `seed`; stops at score 0."""
    rng = np.random.default_rng(seed)
    m = skeleton()
    kw = rewards(m)
    cur = score(m, kw)
    if verbose:
        print('skeleton: score {:.3f}, {:.4f} expected steps'.format(*cur))
    for k in range(rounds):
        if cur[0] <= 0:
            break
        better = []
        for e in edits(m):
            sc = score(apply_edit(m, e), kw)
            if sc is not None and sc[0] < cur[0] - 1e-9:
                better.append((sc, e))
        if not better:
            break
        better.sort(key=lambda b: b[0][0])
        cur, e = better[int(rng.integers(min(3, len(better))))]
        if verbose:
            print(f'edit {k + 1:2d}: {describe(e, m):<30s} -> score {cur[0]:8.3f}, '
                  f'{cur[1]:.4f} expected steps')
        m = apply_edit(m, e)
    return m


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--file', default=SHIPPED, help='layout file to verify (default: shipped)')
    ap.add_argument('--search', action='store_true', help='re-run the search from the skeleton')
    ap.add_argument('--seed', type=int, default=SEARCH_SEED, help='seed of the search')
    ap.add_argument('--out', help='with --search: write the layout found to this file')
    args = ap.parse_args(argv)
    if args.search:
        m = search(args.seed)
        ok = check(m)
        if args.out:
            with open(args.out, 'w') as f:
                f.write(HEADER + render(m))
            print('wrote', args.out)
        if os.path.exists(SHIPPED):
            with open(SHIPPED) as f:
                same = render(parse(f.read())) == render(m)
            print('identical to the shipped layout:', same)
        return 0 if ok else 1
    with open(args.file) as f:
        m = parse(f.read())
    print('layout:', os.path.normpath(args.file), ' header:', m.header)
    ok = check(m)
    print('ALL REQUIREMENTS HOLD' if ok else 'SOME REQUIREMENT FAILS')
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
