"""Kinematic chains and their sensors' heading references; hinges that bend the wrong way.

Sensors that estimate their heading each on their own (Xsens DOT sensors without a common
heading reset, IMUs without a magnetometer) do not share one vertical reference: each reports
``R_i = Y_i^T R_true,i``, with ``Y_i`` a turn about the vertical of its own. Re-zeroing on the
neutral pose hides that at the neutral pose, but a limb's motion is then seen turned by its
``Y_i``: a knee whose sensors use a reference 173 degrees from the other leg's reads bent
backwards, with little cross-talk.

The sensors of one limb usually share a reference (they were reset together), so the heading is
estimated per kinematic chain: the segments linked by joints once the root segment (the pelvis
or torso, whose joint's proximal is ``world``) is taken out. Each chain with a hinge that bends
gets its own heading from :func:`~.joint_angles.heading_from_hinges`; when two chains disagree
by more than :data:`CHAIN_HEADING_TOLERANCE`, the disagreeing chains' sensors are turned about the
vertical onto the reference chain's (:func:`align_references`), with a warning giving both
estimates. Whatever the heading, :func:`warn_wrong_way` warns about a hinge whose flexion is
mostly negative (elbows and knees bend one way, positive in every shipped skeleton).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace

import numpy as np

from gesturecli.ingest import joint_angles as kin
from gesturecli.ingest import spill
from gesturecli.ingest.skeleton import WORLD, Skeleton

#: Heading estimates of two chains further apart than this (rad) are different references.
CHAIN_HEADING_TOLERANCE = float(np.deg2rad(30.0))
#: A hinge is bent in a frame when its flexion is beyond this (rad) either way.
BENT = float(np.deg2rad(5.0))
#: Share of a hinge's bent frames below zero above which it flexes the wrong way.
WRONG_WAY_SHARE = 0.5
#: Cross-talk (RMS, rad) of a chain's hinges under the common heading above which the chains'
#: headings are estimated one by one (below it, and with every hinge flexing positively, they agree).
CHAIN_CROSS_TALK = float(np.deg2rad(10.0))
#: Share of all frames that must be bent for the wrong-way check (a hinge that barely bends is
#: not judged).
MIN_BENT_SHARE = 0.1


@dataclass(frozen=True)
class Chain:
    """Segments linked by joints without the root segment, and the hinges among those joints.

    Attributes
    ----------
    hinges : tuple of str
        Names of the hinge joints of the chain (skeleton order).
    segments : tuple of str
        The chain's segments (skeleton order).
    """

    hinges: tuple[str, ...]
    segments: tuple[str, ...]

    @property
    def name(self) -> str:
        """The chain's name in messages: its hinges' names."""
        return "+".join(self.hinges)


def hinge_chains(skeleton: Skeleton, present) -> list[Chain]:
    """The kinematic chains holding a hinge among the segments ``present``.

    The root segments (distal of a joint whose proximal is ``world``) are taken out; the
    joints between two other present segments link them; each linked group with a hinge joint
    is a chain.

    Parameters
    ----------
    skeleton : Skeleton
    present : collection of str
        Segments that have a stream.

    Returns
    -------
    list of Chain
        In the order of their first hinge in the skeleton.
    """
    roots = {j.distal for j in skeleton.joints if j.proximal == WORLD}
    parent = {s: s for s in present if s not in roots}

    def find(s: str) -> str:
        while parent[s] != s:
            s = parent[s]
        return s

    links = [j for j in skeleton.joints if j.proximal in parent and j.distal in parent]
    for j in links:
        parent[find(j.distal)] = find(j.proximal)
    groups: dict[str, list[str]] = {}
    for s in (s for s in skeleton.segments if s in parent):
        groups.setdefault(find(s), []).append(s)
    chains = []
    for j in skeleton.hinges:
        if j in links and not any(j.name in c.hinges for c in chains):
            group = groups[find(j.distal)]
            hinges = tuple(h.name for h in skeleton.hinges if h in links and h.distal in group)
            chains.append(Chain(hinges=hinges, segments=tuple(group)))
    return chains


def chain_headings(relatives: dict, skeleton: Skeleton, chains: list[Chain]) -> list[tuple[Chain, kin.Heading]]:
    """Each chain's heading from its own hinges (:func:`~.joint_angles.heading_from_hinges`).

    Parameters
    ----------
    relatives : dict of str to Rotation (length T)
        Hinge name -> ``R12`` with a heading of 0.
    skeleton : Skeleton
    chains : list of Chain

    Returns
    -------
    list of (Chain, Heading)
        The chains whose hinges bend enough, like hinges, to give a heading.
    """
    out = []
    for chain in chains:
        found, _ = kin.heading_from_hinges({h: relatives[h] for h in chain.hinges if h in relatives}, skeleton)
        if found is not None:
            out.append((chain, found))
    return out


def reference_turns(found: list[tuple[Chain, kin.Heading]],
                    tolerance: float = CHAIN_HEADING_TOLERANCE) -> tuple[dict[str, float], str]:
    """The turns about the vertical that put every chain on the reference chain's heading reference.

    The reference chain is the one with the most hinges (the first of them on a tie). A chain
    whose heading ``psi_c`` is more than ``tolerance`` from the reference's ``psi_r`` has its
    sensors turned by ``psi_r - psi_c``: with ``R_i = Y_c^T R_true,i``, ``Rz(psi_r - psi_c) R_i`` has
    the reference chain's ``Y_r``.

    Returns
    -------
    turns : dict of str to float
        Segment -> turn (rad, in (-pi, pi]); empty when the chains agree.
    summary : str
        The estimates, ``"l_knee 12.0 deg, r_knee -161.0 deg"``.
    """
    if len(found) < 2:
        return {}, ""
    ref_chain, ref = max(found, key=lambda f: len(f[0].hinges))
    psi_r = np.deg2rad(ref.degrees)
    turns: dict[str, float] = {}
    for chain, heading in found:
        d = float(np.angle(np.exp(1j * (psi_r - np.deg2rad(heading.degrees)))))
        if abs(d) > tolerance:
            turns.update({s: d for s in chain.segments})
    summary = ", ".join(f"{c.name} {h.degrees:.1f} deg" for c, h in found)
    return turns, summary


def chains_agree(relatives: dict, skeleton: Skeleton, chains: list[Chain], common: kin.Heading | None) -> bool:
    """Whether the common heading fits every chain: each hinge flexes positively on average under it
    and each chain's cross-talk stays under :data:`CHAIN_CROSS_TALK` (RMS). The cheap test that spares
    the per-chain fits of :func:`align_references` when the sensors share a reference.
    """
    if common is None:
        return False
    psi = float(np.deg2rad(common.degrees))
    joints = {j.name: j for j in skeleton.hinges}
    for chain in chains:
        hinges = [joints[h] for h in chain.hinges if h in relatives]
        if not hinges:
            continue
        if any(np.mean(kin.hinge_flexion(relatives[j.name], j, psi)) < 0 for j in hinges):
            return False
        cross = np.concatenate([kin.hinge_cross_talk(relatives[j.name], j, psi) for j in hinges])
        if float(np.sqrt(np.mean(cross ** 2))) > CHAIN_CROSS_TALK:
            return False
    return True


def align_references(segments: dict, neutral: dict, relatives: dict, skeleton: Skeleton,
                     common: kin.Heading | None = None) -> str:
    """Turn the sensors of chains whose heading disagrees with the reference chain's, in place.

    Nothing is estimated chain by chain when :func:`chains_agree` under ``common`` (the heading of
    all hinges together, None when that fit failed).

    Parameters
    ----------
    segments : dict of str to OrientationStream
        Segment -> stream; the turned chains' streams are replaced.
    neutral : dict of str to Rotation (single)
        Segment -> neutral orientation; turned as the streams.
    relatives : dict of str to Rotation (length T)
        Hinge name -> ``R12`` with a heading of 0 (before any turn).
    skeleton : Skeleton
    common : Heading or None
        The heading all hinges together give.

    Returns
    -------
    str
        What was done, for the heading's description ("" when the chains agree); the warning
        says it with both estimates.
    """
    from scipy.spatial.transform import Rotation

    chains = hinge_chains(skeleton, segments)
    if len(chains) < 2 or chains_agree(relatives, skeleton, chains, common):
        return ""
    found = chain_headings(relatives, skeleton, chains)
    turns, summary = reference_turns(found)
    if not turns:
        return ""
    ref_chain = max(found, key=lambda f: len(f[0].hinges))[0]
    moved = sorted({c.name for c, _ in found if c.segments[0] in turns})
    amount = ", ".join(f"{name} by {np.degrees(turns[c.segments[0]]):+.1f} deg"
                       for name in moved for c, _ in found if c.name == name)
    roots = [j.distal for j in skeleton.joints if j.proximal == WORLD and j.distal in segments]
    for seg, d in turns.items():
        turn = Rotation.from_euler("z", d)
        segments[seg] = replace(segments[seg], quat=spill.turned(turn, segments[seg].quat))  # in blocks if spilled
        neutral[seg] = turn * neutral[seg]
    root_note = (f"; the joints between {', '.join(roots)} and the chains take {', '.join(roots)}'s sensor "
                 f"to share {ref_chain.name}'s reference: check them" if roots else "")
    warnings.warn(f"the hinges of the kinematic chains disagree on which way the demonstrator faced "
                  f"({summary}): their sensors do not share a heading reference (sensors without a common "
                  f"heading reset); each chain's heading was estimated on its own and {amount} about the "
                  f"vertical onto {ref_chain.name}'s{root_note}. Reset the sensors' headings together before "
                  "recording", stacklevel=4)
    return f"; chains turned onto {ref_chain.name}'s heading reference: {amount} ({summary})"


def warn_wrong_way(angles: np.ndarray, joint_names, skeleton: Skeleton) -> list[str]:
    """Warn about each hinge whose flexion is mostly negative (bent backwards).

    Parameters
    ----------
    angles : ndarray, shape (T, n_joints)
        Output joint angles (radians), columns ``joint_names``.
    joint_names : sequence of str
    skeleton : Skeleton

    Returns
    -------
    list of str
        The joints warned about.
    """
    names = list(joint_names)
    warned = []
    for j in skeleton.hinges:
        dof = j.flexion
        if dof is None or dof.robot_joint not in names:
            continue
        flex = angles[:, names.index(dof.robot_joint)] - dof.offset
        flex = flex[np.isfinite(flex)]
        bent = flex[np.abs(flex) > BENT]
        if flex.size == 0 or bent.size < MIN_BENT_SHARE * flex.size:
            continue
        share = float(np.mean(bent < 0))
        if share > WRONG_WAY_SHARE:
            lo, hi = np.degrees(np.percentile(flex, [1, 99]))
            warnings.warn(f"joint {j.name}: {dof.robot_joint} flexes the wrong way ({lo:.0f}..{hi:.0f} deg, "
                          f"{share:.0%} of its bent frames below zero) where a hinge bends one way (positive): "
                          "check the sensors' heading references, the sensor map (left and right swapped?) and "
                          "the skeleton's sign for it", stacklevel=3)
            warned.append(j.name)
    return warned
