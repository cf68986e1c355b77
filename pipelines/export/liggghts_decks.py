"""The LIGGGHTS input decks of the four bench tests and their STL meshes (LIGGGHTS 3.8).

Each deck reproduces one of kgsim's virtual tests (kgsim.experiments): the same geometry, the
same release and kgsim's time step for that test; ``-var`` overrides are listed at its top.
Patterns (insertion of one body at a given pose with ``insert/pack`` in a tiny region,
``particletemplate/multisphere ... use_density``, ``stdbuf -o0``) follow the project's LIGGGHTS
reference runs.
"""
from __future__ import annotations

import math

import numpy as np

from . import facts
from .calset import CalibratedSet
from .header import fmt
from .liggghts_common import G, SEEDS, SEEDS_DIST, SEED_INSERT, model_words, slope_z0


# ----------------------------------------------------------------------------- STL
def stl(V, T, name: str) -> str:
    out = [f"solid {name}"]
    for tri in T:
        a, b, c = (np.asarray(V[i], float) for i in tri)
        n = np.cross(b - a, c - a)
        n = n / (np.linalg.norm(n) or 1.0)
        out.append(f"facet normal {n[0]:.9e} {n[1]:.9e} {n[2]:.9e}\nouter loop")
        out += [f"vertex {fmt(p[0])} {fmt(p[1])} {fmt(p[2])}" for p in (a, b, c)]
        out.append("endloop\nendfacet")
    out.append(f"endsolid {name}")
    return "\n".join(out) + "\n"


# ----------------------------------------------------------------------------- decks
_PRELUDE = """atom_style granular
atom_modify map array
boundary f f f
newton off
communicate single vel yes
units si
processors * * 1
"""


def _print_body(every: str, file: str) -> str:
    # body centre of mass and quaternion (one body: reduce over the local array)
    return f"""compute msx all multisphere property xcm
compute msq all multisphere property quat
compute bx all reduce max c_msx[1]
compute by all reduce max c_msx[2]
compute bz all reduce max c_msx[3]
compute qw all reduce max c_msq[1]
compute qx all reduce max c_msq[2]
compute qy all reduce max c_msq[3]
compute qz all reduce max c_msq[4]
variable t equal step*dt
variable bx equal c_bx
variable by equal c_by
variable bz equal c_bz
variable qw equal c_qw
variable qx equal c_qx
variable qy equal c_qy
variable qz equal c_qz
fix out all print {every} "${{t}} ${{bx}} ${{by}} ${{bz}} ${{qw}} ${{qx}} ${{qy}} ${{qz}}" file {file} screen no title "# t_s x_m y_m z_m qw qx qy qz (body centre of mass, quaternion body to world)"
"""


def _insert_one(tpl_fix: str) -> str:
    return f"""fix pdd all particledistribution/discrete {SEEDS_DIST[0]} 1 {tpl_fix} 1.0
region rb block ${{xlo}} ${{xhi}} ${{ylo}} ${{yhi}} ${{zlo}} ${{zhi}} units box volume_limit 1e-40
fix ins all insert/pack seed {SEED_INSERT[0]} distributiontemplate pdd verbose no insert_every once overlapcheck no all_in no vel constant 0.0 0.0 0.0 orientation constant ${{QW}} ${{QX}} ${{QY}} ${{QZ}} region rb particles_in_region 1 ntry_mc 1000
"""


_TINY_REGION = """variable xlo equal ${X0}-1e-9
variable xhi equal ${X0}+1e-9
variable ylo equal ${Y0}-1e-9
variable yhi equal ${Y0}+1e-9
variable zlo equal ${Z0}-1e-9
variable zhi equal ${Z0}+1e-9
"""


def bounce_deck(cs: CalibratedSet) -> str:
    b = facts.bodies()["medium"]
    dt = facts.bench_dt("bounce")
    skin = float(b.radii.min()) / 2
    return f"""# Bounce test (paper Figs. 4-5): one stalk released from rest with its lowest point H0 above a
# steel plate, in the orientation of bounce_release/<template>_tilt<deg>.in (the long axis tilted
# TILT deg from the horizontal, kgsim.experiments.bounce orientation (TILT, 0)).  Writes the body's
# centre of mass and quaternion every PEVERY steps to bounce_<template>_tilt<TILT>.dat; the
# rebound height is H1 = e^2 H0 in the lab's definition (kgvision.measure.bounce: the free-flight
# parabolas of the centroid).  kgsim's run: BounceConfig(H0_mm=350, orientation=(TILT, 0)).
#
# run:  liggghts -in bounce.in -var TILT 15            (other: -var TEMPLATE small -var DT ...)
# The release files are for H0 = 0.35 m; for another H0, shift Z0 by the difference.
variable TEMPLATE index medium
variable TILT     index 0
variable DT       index {fmt(dt)}     # kgsim's bounce step: 0.02 of the Rayleigh time of the 4.5 mm sphere
variable AFTER    index 0.40          # s after the contact (kgsim BounceConfig.after_contact_s)
variable HERE     index .
variable OUT      index bounce_${{TEMPLATE}}_tilt${{TILT}}.dat

{_PRELUDE}
include ${{HERE}}/bounce_release/${{TEMPLATE}}_tilt${{TILT}}.in
variable H0 equal 0.35
variable zdom equal ${{Z0}}+0.1
region dom block -1.0 1.0 -1.0 1.0 -0.01 ${{zdom}} units box
create_box 2 dom
neighbor {fmt(skin)} bin
neigh_modify delay 0

include ${{HERE}}/materials.in
include ${{HERE}}/templates.in
timestep ${{DT}}
fix gravi all gravity {G} vector 0.0 0.0 -1.0
# the steel plate: the plane z = 0 (kgsim: a 0.3 m x 0.3 m plate; the stalk lands near its centre)
fix wz all wall/gran {model_words(cs.rolling_model)} primitive type 2 zplane 0.0
fix ms all multisphere
{_TINY_REGION}{_insert_one('pts_${TEMPLATE}')}
variable PEVERY equal round(2e-4/${{DT}})     # 5000 Hz, kgsim BounceConfig.sample_hz
{_print_body('${PEVERY}', '${OUT}')}
variable nsteps equal round((sqrt(2*${{H0}}/{G})+${{AFTER}})/${{DT}})
thermo 20000
thermo_modify lost ignore norm no
run ${{nsteps}}
"""


def slope_deck(cs: CalibratedSet) -> str:
    dt = facts.bench_dt("slope")
    pair = facts.pinned_pair()
    skin = float(pair.radii.min()) / 2
    Ixx, Iyy, Izz = pair.inertia
    return f"""# Slope test (paper Fig. 3): two medium stalks pinned side by side (one rigid body: they cannot
# roll) lie on a 0.30 m x 0.25 m steel plate hinged along the x axis at y = 0; after SETTLE s the
# plate tilts at RATE deg/s from START deg (fix move/mesh rotate).  Writes the body's centre of
# mass and quaternion every PEVERY steps to slope.dat; the onset angle is where the pair has slid
# 0.5 mm down the plate (kgsim.experiments._series.onset_of_sliding), mu = tan(angle).
# kgsim's run: SlopeConfig(orientation="transverse", tilt_rate_deg_s=RATE, start_deg=START).
#
# run:  liggghts -in slope.in                       (paper protocol: from 0 deg at 2 deg/s)
#       liggghts -in slope.in -var START 20 -var RATE 3 -var MAX 26     (a quick look)
variable START  index 0.0       # plate angle at the start [deg]
variable RATE   index 2.0       # tilt rate [deg/s] (kgsim SlopeConfig default)
variable MAX    index 45.0      # last plate angle [deg]
variable SETTLE index 0.15      # s at rest before tilting (kgsim SlopeConfig.settle_s)
variable YAW    index 0.0       # the pair's yaw from across the slope [deg] (transverse = 0)
variable XP     index 0.0       # the pair's place on the plate (plate frame, m)
variable YP     index 0.15
variable DT     index {fmt(dt)}     # kgsim's step: 0.15 of the Rayleigh time of the 4.5 mm sphere
variable HERE   index .
variable OUT    index slope.dat

{_PRELUDE}
region dom block -0.2 0.2 -0.1 0.4 -0.1 0.4 units box
create_box 2 dom
neighbor {fmt(skin)} bin
neigh_modify delay 0
include ${{HERE}}/materials.in
# the pinned pair: kgsim.experiments.slope.pinned_pair (twice the mass; inertia by Steiner)
fix pts_pair all particletemplate/multisphere {SEEDS[4]} atom_type 1 density constant ${{stalk_density}} nspheres {len(pair.radii)} ntry 100000 spheres file ${{HERE}}/templates/pinned_pair.ms scale 1.0 type 1 mass {fmt(pair.mass)} inertia_tensor {fmt(Ixx)} 0.0 0.0 {fmt(Iyy)} 0.0 {fmt(Izz)} use_density
timestep ${{DT}}
fix gravi all gravity {G} vector 0.0 0.0 -1.0
fix plate all mesh/surface file ${{HERE}}/plate.stl type 2 rotate axis 1.0 0.0 0.0 angle ${{START}}
fix wplate all wall/gran {model_words(cs.rolling_model)} mesh n_meshes 1 meshes plate
fix ms all multisphere

# release: lying flat on the plate at START (kgsim: rotated about the hinge by START)
variable a  equal ${{START}}*PI/180
variable hy equal ${{YAW}}*PI/360
variable Z0P equal {fmt(slope_z0(pair))}
variable QW equal cos(${{a}}/2)*cos(${{hy}})
variable QX equal sin(${{a}}/2)*cos(${{hy}})
variable QY equal -sin(${{a}}/2)*sin(${{hy}})
variable QZ equal cos(${{a}}/2)*sin(${{hy}})
variable X0 equal ${{XP}}
variable Y0 equal ${{YP}}*cos(${{a}})-${{Z0P}}*sin(${{a}})
variable Z0 equal ${{YP}}*sin(${{a}})+${{Z0P}}*cos(${{a}})
{_TINY_REGION}fix pdd all particledistribution/discrete {SEEDS_DIST[4]} 1 pts_pair 1.0
region rb block ${{xlo}} ${{xhi}} ${{ylo}} ${{yhi}} ${{zlo}} ${{zhi}} units box volume_limit 1e-40
fix ins all insert/pack seed {SEED_INSERT[0]} distributiontemplate pdd verbose no insert_every once overlapcheck no all_in no vel constant 0.0 0.0 0.0 orientation constant ${{QW}} ${{QX}} ${{QY}} ${{QZ}} region rb particles_in_region 1 ntry_mc 1000

variable PEVERY equal round(0.005/${{DT}})     # 200 Hz, kgsim SlopeConfig.sample_hz
{_print_body('${PEVERY}', '${OUT}')}
thermo 50000
thermo_modify lost ignore norm no
variable nsettle equal round(${{SETTLE}}/${{DT}})
run ${{nsettle}}
# tilt: a full turn in 360/RATE s, about the hinge (the x axis), +y side up
variable period equal 360.0/${{RATE}}
fix tilt all move/mesh mesh plate rotate origin 0.0 0.0 0.0 axis 1.0 0.0 0.0 period ${{period}}
variable ntilt equal round((${{MAX}}-${{START}})/${{RATE}}/${{DT}})
run ${{ntilt}}
"""


# the box, the materials, the templates, the step and gravity of the stacking and throw decks
_BOX = f"""create_box 2 dom
neighbor 0.001125 bin
neigh_modify delay 0
include ${{HERE}}/materials.in
include ${{HERE}}/templates.in
timestep ${{DT}}
fix gravi all gravity {G} vector 0.0 0.0 -1.0
"""


def _mix_fixes() -> str:
    b = facts.bodies()
    total = sum(x.ratio for x in b.values())
    w = " ".join(f"pts_{n} {fmt(b[n].ratio / total)}" for n in facts.TEMPLATE_NAMES)
    return (f"fix pdd_mix all particledistribution/discrete/numberbased {SEEDS_DIST[0]} 4 {w}\n")


def pile_deck(cs: CalibratedSet) -> str:
    from kgsim.experiments.pile import PileConfig
    c = PileConfig()
    dt = facts.bench_dt("pile")
    r_top = c.funnel_top_diameter_mm / 2000
    z_top = c.outlet_z + c.funnel_height_mm / 1000
    r_ins = 0.85 * r_top
    return f"""# Stacking test (paper Figs. 9-10): a steel funnel (top {c.funnel_top_diameter_mm:g} mm, outlet
# {c.funnel_outlet_diameter_mm:g} mm, height {c.funnel_height_mm:g} mm; kgsim PileConfig) whose outlet is {c.outlet_above_plate_mm:g} mm above a
# steel plate is filled with N stalks of the paper's 6:15:3:7 mix while a gate closes the
# outlet; the gate is removed and the stalks run out into a pile.  Writes the spheres at the
# end to pile_end.dump (id type x y z radius); the repose angle is measured from the pile's
# side view (kgvision.measure.pile on a projection, as kgsim.experiments.pile does).
# Insertion is LIGGGHTS's own (random, seeded), not kgsim's factory: statistically alike.
#
# run:  liggghts -in pile.in                   (-var N 200 -var RUN 6.0)
variable N      index {c.n_stalks}
variable FILL   index 0.8       # s to fall into the funnel and settle on the gate
variable RUN    index {c.max_s:g}       # s after the gate opens (kgsim PileConfig.max_s)
variable DT     index {fmt(dt)}   # kgsim's step: 0.15 of the Rayleigh time of the 2.25 mm sphere
variable HERE   index .

{_PRELUDE}
region dom block -{c.plate_half_mm / 1000:g} {c.plate_half_mm / 1000:g} -{c.plate_half_mm / 1000:g} {c.plate_half_mm / 1000:g} -0.01 {z_top + 0.5:g} units box
{_BOX}fix funnel all mesh/surface file ${{HERE}}/funnel.stl type 2
fix gate all mesh/surface file ${{HERE}}/gate.stl type 2
fix wmesh all wall/gran {model_words(cs.rolling_model)} mesh n_meshes 2 meshes funnel gate
fix wz all wall/gran {model_words(cs.rolling_model)} primitive type 2 zplane 0.0
fix ms all multisphere
{_mix_fixes()}region ins cylinder z 0.0 0.0 {fmt(r_ins)} {fmt(z_top + 0.02)} {fmt(z_top + 0.42)} units box
fix ins all insert/pack seed {SEED_INSERT[1]} distributiontemplate pdd_mix verbose no insert_every once overlapcheck yes all_in yes orientation random vel constant 0.0 0.0 0.0 region ins particles_in_region ${{N}} ntry_mc 100000
thermo 20000
thermo_modify lost ignore norm no
variable nfill equal round(${{FILL}}/${{DT}})
run ${{nfill}}
# open the outlet: the walls without the gate
unfix wmesh
fix wfunnel all wall/gran {model_words(cs.rolling_model)} mesh n_meshes 1 meshes funnel
variable nrun equal round(${{RUN}}/${{DT}})
run ${{nrun}}
dump dend all custom 1 pile_end.dump id type x y z radius
run 1
"""


def throw_deck(cs: CalibratedSet) -> str:
    from kgsim.experiments.throw import ThrowConfig
    c = ThrowConfig()
    dt = facts.bench_dt("throw")
    H = c.chamber_height_mm / 1000
    r_in = 0.8 * c.funnel_top_diameter_mm / 2000
    z0 = H + c.funnel_height_mm / 1000 + 0.02
    out = c.outlet
    return f"""# Throwing test (paper Figs. 11-12): a throwing plate with {c.n_vanes} vanes spins at RPM about the vertical
# axis in a steel chamber (radius {c.chamber_radius_mm:g} mm, height {c.chamber_height_mm:g} mm; kgsim ThrowConfig); a funnel on the cover
# feeds N stalks; the vanes fling them out of the tangential duct along +x.  The duct's exit
# (the lab's origin) is at x, y, z = {out[0]:g}, {out[1]:g}, {out[2]:g} m; the landing level is {c.drop_mm:g} mm below it.
# Writes the bodies' centres of mass every 1/{c.camera_fps:g} s (the lab camera) to throw.dump
# (multisphere body id, x, y, z) for the trajectories.  Meshes: throw_static.stl (wall, cover,
# duct, funnel), throw_rotor.stl (plate and vanes), from kgsim.experiments.throw.chamber_meshes.
# Insertion is LIGGGHTS's own (random, seeded), not kgsim's factory.
#
# run:  liggghts -in throw.in -var RPM 500      (paper: 400, 500, 600, 700 rpm)
variable RPM    index {c.rpm:g}
variable N      index {c.n_stalks}
variable RUN    index {c.max_s:g}       # s (kgsim ThrowConfig.max_s)
variable DT     index {fmt(dt)}   # kgsim's step: 0.15 of the Rayleigh time of the 2.25 mm sphere
variable HERE   index .

{_PRELUDE}
region dom block -0.2 2.5 -0.2 0.2 -1.0 0.5 units box
{_BOX}fix static all mesh/surface file ${{HERE}}/throw_static.stl type 2
fix rotor all mesh/surface file ${{HERE}}/throw_rotor.stl type 2
fix wmesh all wall/gran {model_words(cs.rolling_model)} mesh n_meshes 2 meshes static rotor
variable period equal 60.0/${{RPM}}
fix spin all move/mesh mesh rotor rotate origin 0.0 0.0 0.0 axis 0.0 0.0 1.0 period ${{period}}
fix ms all multisphere
{_mix_fixes()}region ins cylinder z 0.0 0.0 {fmt(r_in / math.sqrt(2))} {fmt(z0)} {fmt(z0 + 0.15)} units box
fix ins all insert/pack seed {SEED_INSERT[2]} distributiontemplate pdd_mix verbose no insert_every once overlapcheck yes all_in yes orientation random vel constant 0.0 0.0 0.0 region ins particles_in_region ${{N}} ntry_mc 100000
compute msx all multisphere property xcm
variable dumpevery equal round(1.0/{c.camera_fps:g}/${{DT}})
dump dthrow all local ${{dumpevery}} throw.dump c_msx[1] c_msx[2] c_msx[3]
thermo 20000
thermo_modify lost ignore norm no
variable nrun equal round(${{RUN}}/${{DT}})
run ${{nrun}}
"""
