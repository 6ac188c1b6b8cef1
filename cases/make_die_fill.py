"""Write cases/die_fill_simple.nml or cases/die_fill_stepped.nml: metal powder filling a die
from a moving shoe, in vacuum (thesis Paper B; Wu & Cocks experiments;
docs/validation.md).

Geometry (plane strain, metres): the table top is y = 0; the simple die is the cavity
0 <= x <= 5 mm, -38 mm <= y <= 0; the stepped die is 23 mm x 23 mm with a block 14 mm wide and
11 mm high standing on its floor, leaving a 6 mm wide and a 3 mm narrow section beside it
(`--direction WN`: the shoe meets the wide section first; `NW`: the narrow one). The shoe is two
walls 60 mm apart holding 11 mm (simple) or 12 mm (stepped) of powder on the table; its front
wall starts one spacing short of the die and the shoe moves at the shoe speed until its rear
wall has passed the die, then on for `settle` seconds while the die settles (the table reaches
past the shoe's final position). All walls are layers of virtual particles with Coulomb
friction 0.15. The die's top edges and the block's top edges are convex corner blocks
(`corner_normal`): powder beside a face sees that face, powder beyond both sees the edge; the
die floor owns its bottom corners.

    python cases/make_die_fill.py [--die simple|stepped] [--direction WN|NW] [--speed 0.2]
                                  [--spacing 0.5e-3] [--reading p|I1|q] [--alpha A]
                                  [--table-friction 0.15] [--density summation] [--settle 0.15]
                                  [--out FILE]
    python cases/make_die_fill.py --measure OUT.h5                  # simple die: fill ratios
    python cases/make_die_fill.py --die stepped --direction WN --measure OUT.h5   # section densities

The thesis gives the Drucker-Prager surface as (d, k) = (10 Pa, 0.67) without saying whether k
multiplies the pressure or I1 (docs/validation.md). `--reading p`: sqrt(J2) = d + k p,
so alpha = k / 3 in f = sqrt(J2) + alpha I1 - k_dp (tension positive); `--reading I1`:
sqrt(J2) = d - k I1, alpha = k; the cohesion term is d in both. `--reading q`: q = sqrt(3 J2) =
d + k p, alpha = k / (3 sqrt 3), k_dp = d / sqrt 3 (READINGS).

State. The case runs to the end with summation density (default) and, checked at 1 mm,
with continuity density; the powder flows into the die, stays on its floor and settles (at
2900-3150 kg/m3 in the die; none passes a wall or falls off the table).
Still open: stream particles that meet a wall without stress are put back by keep_out_of_walls
(10^5 returns per run); a few particles ride under the shoe's walls on the table surface; and a
grain landing on the die floor can carry a pressure its density does not show (1 mm, 250 mm/s: one
particle at 2600 kg/m3, eps_v 0.08 from the floor pairs, 4.4 kPa, fired up at 1.8 m/s).

Fill ratio delta = filled height / die height after settling (`fill_ratio`), summation
density, 0.5 mm, against Wu & Cocks's delta = min(1, (167.6 / v)^1.2) (`python bench/die_fill.py`):

    v (mm/s)   reference   reading p        reading I1       reading q        alpha = 0.17, d
    150        1.000       0.997 (-0.3 %)   0.979 (-2.1 %)   0.996 (-0.4 %)   -
    200        0.809       0.845 (+4.5 %)   0.791 (-2.3 %)   0.998 (+23 %)    0.990 (+22 %)
    250        0.619       0.509 (-18 %)    0.473 (-24 %)    0.867 (+40 %)    0.657 (+6.1 %)
    300        0.497       0.353 (-29 %)    0.365 (-27 %)    0.623 (+25 %)    0.472 (-5.1 %)
    350        0.413       0.329 (-20 %)    0.302 (-27 %)    0.471 (+14 %)    -

(reading q: q = sqrt(3 J2) = d + k p, see READINGS; alpha = 0.17 is not a reading but a
friction coefficient between q's 0.129 and p's 0.223, run to see how the curve moves.) No
reading meets the 10 % acceptance band at 200, 250 and 300 mm/s. Nor, on this evidence, does any constant
friction coefficient with the thesis's d: interpolating between alpha = 0.17 and p's 0.223,
10 % at 200 mm/s (delta <= 0.890) needs alpha >= 0.207 and 10 % at 300 mm/s (delta >= 0.447)
needs alpha <= 0.181. Put another way, meeting both needs delta(200) / delta(300) <= 0.890 /
0.447 = 1.99 (the reference's ratio is 1.63), and the runs give 2.1-2.4 (p 2.39, I1 2.16, alpha
0.17 2.10; q, weaker still, fills the die at 200 mm/s and is 25 % high at 300). A weaker powder
shifts the curve up but not its slope: the fill ratio falls as v^-1.8 to v^-2.2 between 200 and
300 mm/s (p 2.15, I1 1.90, alpha 0.17 1.83), against the experiments' v^-1.2. That slope is the
one of powder falling through the opening as it passes over it at the shoe's speed: a layer
unsupported for a time x / v at a distance x past the die's edge falls at g x / v, which takes
g W^2 / (2 v) of area per second through a die W wide while the shoe's L of powder passes, L /
v, so gravity alone fills a die D deep to g W L / (2 v^2 D) (W = 5 mm, L = 60 mm, D = 38 mm:
0.97 / 0.62 / 0.43 at 200 / 250 / 300 mm/s for an unstrained column falling freely; the
overburden can push a weak powder faster, as reading q does). In the runs the powder over the
die bridges the opening as one layer, pushed along by the shoe's rear wall, and the die fills
through a stream one or two particles wide along its far wall; the experiments' nose flow does
not appear. Table friction 0 instead of 0.15 (`--table-friction 0`: 0.500 / 0.348 at 250 / 300
mm/s) and artificial stress off (250 mm/s: 0.504) change
little. Resolution (reading p): 250 mm/s 0.46 / 0.51 / 0.58 / 0.578 and 300 mm/s 0.36 / 0.35 /
0.405 / 0.398 at 1 / 0.5 / 0.35 / 0.25 mm (0.25 mm: 13833 particles, about 20 min a run on one
thread), converged by 0.35 mm; 200 mm/s 0.721 / 0.845 / 0.903 at 1 / 0.5 / 0.35 mm (continuity
density at 1 mm: 0.765). So at 0.35 mm reading p is +12 / -7 / -19 % at 200 / 250 / 300 mm/s,
delta(200) / delta(300) = 2.23; alpha 0.17 at 0.35 mm and 300 mm/s gives 0.493 (-0.8 %), its
200 mm/s already full at 0.5 mm (one thread, 9-10 min a run). The
thesis's (d, k) come from an inverse fit to its own code at these three speeds (Paper B), and
they do not carry over to this one.

Stepped die (200 mm/s, reading p, summation density): the section densities over the mean of
the whole die (`section_densities`: a section's mass over its particles' volume m / rho) against
Wu & Cocks's measurements (thesis Table 1: WN 1.0148 / 0.9816 / 0.9985, NW 1.0126 / 0.9656 /
1.0010 for bottom wide / bottom narrow / top; the thesis's own simulation: WN 0.9848 / 0.9841 /
1.0050, NW 0.9776 / 0.9621 / 1.0090):

    spacing   WN: wide / narrow / top      NW: wide / narrow / top      one run, one thread
    1 mm      0.993 / 1.006 / 1.001        1.000 / 0.955 / 1.005        25 s
    0.75 mm   0.994 / 0.995 / 1.002        0.992 / 0.948 / 1.008        60 s
    0.5 mm    0.998 / 0.981 / 1.003        0.999 / 0.960 / 1.005        2.6 min

At 0.5 mm every section is within 1.7 % of the experiment and the narrow section is the lowest
in both directions, lower in NW than in WN as measured; at 0.75 mm and 1 mm the WN narrow
section is not yet below the wide one (the narrow section is four and three particles across).
Like the thesis's simulation, the bottom wide section comes out below the experiment (by 1.4-1.6 %,
the thesis's by 3.0-3.5 %). The die is filled to 0.96 of its volume at 3150 kg/m3; the
powder beside the walls is looser (lower summation density), as in the thesis's Figure 8.
"""
import argparse
from pathlib import Path

DIE_WIDTH, DIE_DEPTH = 5.0e-3, 38.0e-3
SHOE_LENGTH, POWDER_HEIGHT, SHOE_WALL_HEIGHT = 60.0e-3, 11.0e-3, 15.0e-3
# the stepped die (Paper B, Figure 5; docs/validation.md): 23 mm x 23 mm with an inner block
# (the inner bottom punch) 14 mm wide and 11 mm high on its floor, leaving a 3 mm narrow and a
# 6 mm wide bottom section; the shoe holds 12 mm of powder
STEPPED_WIDTH, STEPPED_DEPTH = 23.0e-3, 23.0e-3
BLOCK_WIDTH, BLOCK_HEIGHT, NARROW, WIDE = 14.0e-3, 11.0e-3, 3.0e-3, 6.0e-3
STEPPED_POWDER_HEIGHT = 12.0e-3
DENSITY, BULK, SHEAR = 3150.0, 54_700.0, 28_200.0
THESIS_D, THESIS_K = 10.0, 0.67
#: The readings of the thesis's f(I1, J2) = 0 with (d, k): (alpha, k_dp) of the solver's
#: f = sqrt(J2) + alpha I1 - k_dp (tension positive). 'p': sqrt(J2) = d + k p; 'I1':
#: sqrt(J2) = d - k I1; 'q': q = sqrt(3 J2) = d + k p, the p-q form of powder mechanics (friction
#: angle atan k = 33.8 deg in the p-q plane), which is not what the thesis's formula says (it has
#: sqrt(J2)) but is how such (d, k) are often meant.
READINGS = {"p": (THESIS_K / 3.0, THESIS_D), "I1": (THESIS_K, THESIS_D),
            "q": (THESIS_K / (3.0 * 3.0**0.5), THESIS_D / 3.0**0.5)}
FRICTION = 0.15
LAYERS = 3
# below 80 % of the fill density a particle has lost its contacts: a loose stream in free fall
SEPARATION = 0.8


def stepped_layout(direction):
    """The stepped die's sections in x (metres, die from 0 to STEPPED_WIDTH): the shoe moves
    toward +x, so it meets the die's left side first. WN (wide to narrow; the thesis's shoe
    moving right to left in its Figure 5): the wide section is on the left; NW: the narrow one."""
    if direction == "WN":
        wide, narrow = (0.0, WIDE), (STEPPED_WIDTH - NARROW, STEPPED_WIDTH)
    elif direction == "NW":
        narrow, wide = (0.0, NARROW), (STEPPED_WIDTH - WIDE, STEPPED_WIDTH)
    else:
        raise ValueError(f"direction must be 'WN' or 'NW', got {direction!r}")
    block = (min(wide[1], narrow[1]), max(wide[0], narrow[0]))
    return {"wide": wide, "narrow": narrow, "block": block}


def particles_group(comment, **entries):
    """One &particles group of a case file, the entries in the order given."""
    lines = [f"&particles                  ! {comment}"]
    for key, value in entries.items():
        if isinstance(value, bool):
            text = ".true." if value else ".false."
        elif isinstance(value, str):
            text = f"'{value}'"
        elif isinstance(value, (list, tuple)):
            text = ", ".join(repr(float(x)) for x in value)
        else:
            text = str(value)
        lines.append(f"  {key} = {text}")
    return "\n".join(lines + ["/"])


def powder_header(name, t_end, output_interval, density="summation", reading="p", alpha=None):
    """The &run, &sph and &material groups of a die-filling case: plane strain under gravity,
    the thesis's kernel and h = 1.05 spacing, the Distaloy AE powder in the chosen reading
    (or, for a sensitivity study, the friction coefficient `alpha` with the cohesion d)."""
    if alpha is None:
        alpha, cohesion = READINGS[reading]
    else:
        cohesion = THESIS_D
    return f"""&run
  name = '{name}'
  dimension = 2
  t_end = {t_end!r}
  cfl = 0.2
  output_interval = {output_interval!r}
  gravity = 0.0, -9.81
/
&sph
  kernel = 'cubic_spline'
  density = '{density}'
  search = 'cell_list'
  h_factor = 1.05
  alpha = 0.1
  beta = 0.0
  artificial_stress = 0.5
  artificial_stress_exponent = 2.55
/
&material
  id = 1
  model = 'drucker_prager'
  reference_density = {DENSITY!r}
  bulk_modulus = {BULK!r}
  shear_modulus = {SHEAR!r}
  dp_alpha = {alpha!r}
  dp_k = {cohesion!r}
  separation_density = {SEPARATION * DENSITY!r}
/
"""


def die_walls(spacing, width, depth, table_from, table_to, block=None, friction=FRICTION,
              table_friction=FRICTION):
    """Wall groups of a die cut into the table top y = 0: cavity 0 <= x <= width, -depth <= y <= 0,
    tables from x = table_from to the die and from the die to table_to, and optionally a block
    (x0, x1, height) standing on the die floor. Convex corners (the die's top edges, the block's
    top edges) are corner blocks; the die floor owns its concave corners."""
    wall = LAYERS * spacing

    def solid(comment, lower, upper, normal, corner=None, mu=friction):
        entries = dict(shape="rectangle", x_min=lower, x_max=upper, spacing=spacing, density=DENSITY,
                       wall=True, wall_normal=normal)
        if corner is not None:
            entries["corner_normal"] = corner
        entries["friction"] = mu
        return particles_group(comment, **entries)

    up, left, right = [0.0, 1.0], [-1.0, 0.0], [1.0, 0.0]
    groups = [
        solid("table left of the die", [table_from, -wall], [-wall, 0.0], up, mu=table_friction),
        # the die's top edges are convex corners between the die wall and the table top: powder
        # beside either face sees that face, powder beyond both sees the edge
        solid("die, top left corner", [-wall, -wall], [0.0, 0.0], right, up),
        solid("die, top right corner", [width, -wall], [width + wall, 0.0], left, up),
        solid("table right of the die", [width + wall, -wall], [table_to, 0.0], up, mu=table_friction),
        solid("die, left wall", [-wall, -depth], [0.0, -wall], right),
        solid("die, right wall", [width, -depth], [width + wall, -wall], left),
        solid("die floor (owns the corners)", [-wall, -depth - wall], [width + wall, -depth], up),
    ]
    if block is not None:
        # a hollow shell LAYERS thick: the kernel support (2 h = 2.1 spacings) does not reach
        # its inside from the powder
        x0, x1, height = block
        top = -depth + height
        groups += [
            solid("block, top left corner", [x0, top - wall], [x0 + wall, top], left, up),
            solid("block, top", [x0 + wall, top - wall], [x1 - wall, top], up),
            solid("block, top right corner", [x1 - wall, top - wall], [x1, top], right, up),
            solid("block, left side", [x0, -depth], [x0 + wall, top - wall], left),
            solid("block, right side", [x1 - wall, -depth], [x1, top - wall], right),
        ]
    return groups


def case_text(speed=0.2, spacing=0.5e-3, reading="p", settle=0.15, name=None, density="summation",
              die="simple", direction="WN", table_friction=FRICTION, alpha=None):
    """The case file of a die filled from a moving shoe: `die` 'simple' (5 mm x 38 mm) or
    'stepped' (23 mm x 23 mm with the inner block; `direction` 'WN' or 'NW')."""
    if die == "simple":
        width, depth, powder, block = DIE_WIDTH, DIE_DEPTH, POWDER_HEIGHT, None
        name = name or "die_fill_simple"
        die_line = "Die 5 mm wide and 38 mm deep below the table top y = 0"
    elif die == "stepped":
        layout = stepped_layout(direction)
        width, depth, powder = STEPPED_WIDTH, STEPPED_DEPTH, STEPPED_POWDER_HEIGHT
        block = (layout["block"][0], layout["block"][1], BLOCK_HEIGHT)
        name = name or f"die_fill_stepped_{direction}"
        die_line = (f"Stepped die 23 mm x 23 mm below the table top y = 0 with a block 14 mm wide and\n"
                    f"! 11 mm high on its floor. {direction}: the shoe (moving to +x) passes the "
                    f"{'wide (6 mm) section first, then the narrow (3 mm)' if direction == 'WN' else 'narrow (3 mm) section first, then the wide (6 mm)'}")
    else:
        raise ValueError(f"die must be 'simple' or 'stepped', got {die!r}")
    wall = LAYERS * spacing
    rear_start = -spacing - SHOE_LENGTH                  # front wall one spacing short of the die
    travel = width + SHOE_LENGTH + 2.0 * spacing + wall  # the rear wall clears the die
    t_end = travel / speed + settle
    # the table reaches past the shoe's front wall at the end, settling included (a shorter one
    # let the shoe push powder off its far end, which then fell at g)
    table_reach = -spacing + speed * t_end + 2.0 * wall
    v = [speed, 0.0]
    groups = [particles_group("powder in the shoe", shape="rectangle", x_min=[rear_start, 0.0],
                              x_max=[rear_start + SHOE_LENGTH, powder], spacing=spacing, density=DENSITY,
                              velocity=v)]
    groups += die_walls(spacing, width, depth, rear_start - 2.0 * wall, table_reach, block,
                        table_friction=table_friction)
    groups += [
        particles_group("shoe, rear wall (moving)", shape="rectangle", x_min=[rear_start - wall, 0.0],
                        x_max=[rear_start, SHOE_WALL_HEIGHT], spacing=spacing, density=DENSITY, wall=True,
                        wall_normal=[1.0, 0.0], friction=FRICTION, velocity=v),
        particles_group("shoe, front wall (moving)", shape="rectangle", x_min=[rear_start + SHOE_LENGTH, 0.0],
                        x_max=[rear_start + SHOE_LENGTH + wall, SHOE_WALL_HEIGHT], spacing=spacing,
                        density=DENSITY, wall=True, wall_normal=[-1.0, 0.0], friction=FRICTION, velocity=v),
    ]
    friction_line = ("Wall friction 0.15 on the die, the table and the shoe" if table_friction == FRICTION else
                     f"Wall friction 0.15 on the die and the shoe, {table_friction:g} on the table")
    options = f"--die {die}" + (f" --direction {direction}" if die == "stepped" else "")
    if alpha is not None:
        options += f" --alpha {alpha!r}"
    if table_friction != FRICTION:
        options += f" --table-friction {table_friction!r}"
    header = f"""! Metal powder die filling (thesis Paper B; Wu & Cocks; docs/validation.md).
! Written by cases/make_die_fill.py {options} --speed {speed} --spacing {spacing} --reading {reading}.
! Plane strain, vacuum. {die_line}.
! A shoe 60 mm long with {powder * 1e3:g} mm of powder (3150 kg/m3) slides over it at {speed * 1e3:g} mm/s until its
! rear wall has passed, then the die settles for {settle} s. {friction_line}.
! Powder: G = 28 200 Pa, K = 54 700 Pa, Drucker-Prager from the thesis's (d, k) = (10 Pa, 0.67)
! {reading_line(reading, alpha)}; h = 1.05 x spacing as the thesis.
! Measure a finished run: python cases/make_die_fill.py {options} --measure OUT.h5
"""
    return header + powder_header(name, t_end, t_end / 40.0, density, reading, alpha) + "\n".join(groups) + "\n"


def reading_line(reading, alpha=None):
    """How the case reads the thesis's (d, k), for its header."""
    if alpha is not None:
        return f"not a reading: sensitivity run with alpha = {alpha:g} and the cohesion d"
    return {"p": "read as sqrt(J2) = d + k p (alpha = k/3)", "I1": "read as sqrt(J2) = d + k (-I1) (alpha = k)",
            "q": "read as q = sqrt(3 J2) = d + k p (alpha = k/(3 sqrt 3), k_dp = d/sqrt 3)"}[reading]


def fill_ratio(path, frame=-1):
    """Fill ratios of a results file at a frame (default the last, after settling):
    `delta` = filled height / die height, the height being the mean over columns one spacing
    wide of the top particle's centre plus half a spacing (the Wu & Cocks / thesis definition);
    `delta_min`, `delta_max` the lowest and highest column; `delta_mass` = powder mass in the
    die / (3150 kg/m3 x die area); `rho_die` the mean density of the powder in the die. Powder
    up to half a spacing into a die wall counts as in the die (keep_out_of_walls holds particles
    on a wall's surface; the margin is kept so that a small leak would not change the count)."""
    import numpy as np
    from pysph_fortran import Results

    with Results(path) as results:
        first, last = results.frame(0), results.frame(frame)
    real = last["type"] == 1
    spacing = float(first["mass"][first["type"] == 1][0] / DENSITY) ** 0.5     # plane strain
    x, y = last["x"][real], last["y"][real]
    in_die = (y < 0.0) & (x > -0.5 * spacing) & (x < DIE_WIDTH + 0.5 * spacing)
    columns = max(1, int(round(DIE_WIDTH / spacing)))
    heights = []
    for k in range(columns):
        column = in_die & (np.clip(x, 0.0, DIE_WIDTH * (1.0 - 1.0e-12)) // (DIE_WIDTH / columns) == k)
        heights.append(y[column].max() + 0.5 * spacing + DIE_DEPTH if column.any() else 0.0)
    heights = np.array(heights) / DIE_DEPTH
    return {"delta": float(heights.mean()), "delta_min": float(heights.min()), "delta_max": float(heights.max()),
            "delta_mass": float(last["mass"][real][in_die].sum() / (DENSITY * DIE_WIDTH * DIE_DEPTH)),
            "rho_die": float(last["rho"][real][in_die].mean()) if in_die.any() else 0.0}


def section_densities(path, direction, frame=-1):
    """Densities of the stepped die's sections at a frame (default the last), each divided by
    the mean over the whole die as the thesis's Table 1 does: 'bottom_wide' and 'bottom_narrow'
    (beside the block, below its top), 'top' (above the block's top, up to the table top). A
    section's density is its powder's mass over its particles' volume m / rho, so an
    unfilled corner does not count as empty space. Also the mean density itself ('mean',
    kg/m3), the particle counts and the powder mass in the die over its volume at 3150 kg/m3
    ('fill')."""
    import numpy as np
    from pysph_fortran import Results

    layout = stepped_layout(direction)
    with Results(path) as results:
        first, last = results.frame(0), results.frame(frame)
    real = last["type"] == 1
    spacing = float(first["mass"][first["type"] == 1][0] / DENSITY) ** 0.5     # plane strain
    x, y, m, rho = last["x"][real], last["y"][real], last["mass"][real], last["rho"][real]
    top = -STEPPED_DEPTH + BLOCK_HEIGHT
    # half a spacing into a wall counts as in the die (keep_out_of_walls holds particles on it)
    in_die = (y < 0.0) & (x > -0.5 * spacing) & (x < STEPPED_WIDTH + 0.5 * spacing)
    sections = {
        "bottom_wide": in_die & (y < top) & (x < layout["wide"][1] + 0.5 * spacing) & (x > layout["wide"][0] - 0.5 * spacing),
        "bottom_narrow": in_die & (y < top) & (x < layout["narrow"][1] + 0.5 * spacing)
        & (x > layout["narrow"][0] - 0.5 * spacing),
        "top": in_die & (y >= top),
    }

    def density(selected):
        return float(m[selected].sum() / (m[selected] / rho[selected]).sum()) if selected.any() else 0.0

    inside = sections["bottom_wide"] | sections["bottom_narrow"] | sections["top"]
    mean = density(inside)
    cavity = STEPPED_WIDTH * STEPPED_DEPTH - BLOCK_WIDTH * BLOCK_HEIGHT
    out = {name: density(selected) / mean if mean > 0.0 else 0.0 for name, selected in sections.items()}
    out.update({"mean": mean, "fill": float(m[inside].sum() / (DENSITY * cavity))})
    out.update({f"n_{name}": int(selected.sum()) for name, selected in sections.items()})
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--die", choices=["simple", "stepped"], default="simple", help="which die (default simple)")
    parser.add_argument("--direction", choices=["WN", "NW"], default="WN",
                        help="stepped die: the shoe passes the wide section first (WN) or the narrow (NW)")
    parser.add_argument("--speed", type=float, default=0.2, help="shoe speed, m/s (default 0.2)")
    parser.add_argument("--spacing", type=float, default=0.5e-3, help="particle spacing, m (default 0.5e-3)")
    parser.add_argument("--reading", choices=sorted(READINGS), default="p",
                        help="how the thesis's (d, k) are read (default p; see READINGS)")
    parser.add_argument("--alpha", type=float, default=None,
                        help="sensitivity runs: this friction coefficient with the cohesion d instead of a reading")
    parser.add_argument("--table-friction", type=float, default=FRICTION,
                        help=f"Coulomb friction of the table under the shoe (default {FRICTION})")
    parser.add_argument("--density", choices=["summation", "continuity"], default="summation",
                        help="density form (default summation)")
    parser.add_argument("--settle", type=float, default=0.15,
                        help="time after the shoe has passed, s (default 0.15: the fall to the floor takes 0.09 s)")
    parser.add_argument("--measure", type=Path, metavar="RESULTS",
                        help="instead of writing a case, print the fill ratios (simple die) or section "
                             "densities (stepped) of a finished run")
    parser.add_argument("--out", type=Path, default=None,
                        help="case file to write (default cases/die_fill_simple.nml or die_fill_stepped.nml)")
    args = parser.parse_args()
    if args.measure:
        values = fill_ratio(args.measure) if args.die == "simple" else section_densities(args.measure, args.direction)
        print(", ".join(f"{key} {value:.4g}" for key, value in values.items()))
        return
    out = args.out or Path(__file__).resolve().parent / f"die_fill_{args.die}.nml"
    out.write_text(case_text(args.speed, args.spacing, args.reading, args.settle, density=args.density,
                             die=args.die, direction=args.direction, table_friction=args.table_friction,
                             alpha=args.alpha))
    print("wrote", out)


if __name__ == "__main__":
    main()
