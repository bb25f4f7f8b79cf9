"""The Session's grasp quality: a planned, scored pool (studio.grasp.pool.build_pool) and one grasp's view."""

from __future__ import annotations

import numpy as np

from cad.assembly import assemble
from objects.library import list_objects
from studio.errors import StudioError
from studio.grasp.pool import GraspPool, build_pool
from studio.session.jobs import CancelFn, FractionFn, check_cancel
from studio.session.scene import ScenePart
from studio.session.state import design_of
from studio.session.views import GraspView
from studio.sim.layout import placed_object


class GraspsPart(ScenePart):
    """Grasps planned with the object-slicing planner on the current object or the library."""

    def plan_grasps(self, num_grasps: int = 42, *, library: bool = False, seed: int = 0, lying: bool = False,
                    progress: FractionFn | None = None, cancel: CancelFn | None = None) -> GraspPool:
        """Plan grasps with the object-slicing planner and score them (volume, epsilon, Q).

        Args:
            num_grasps: grasps per object (the paper: 760 over 18 objects, about 42 each).
            library: plan over every library object (the paper's pool) instead of the current one.
            seed: the planner's seed.
            lying: plan on each object as the top trial places it (an elongated one laid on its
                side, e.g. the lying PET bottle; `studio.sim.layout.placed_object`), as `studio plan --lying`.
            progress: called with the fraction done; cancel: polled between objects.

        Returns:
            The GraspPool (studio.grasp.pool), also kept as `pool` for browsing.
        """
        objs = list_objects() if library else [self._require_object("plan grasps")]
        if lying:
            objs = [placed_object(o) for o in objs]

        def after_object(done: int, total: int) -> None:
            if progress is not None:
                progress(done / total)
            if done < total:
                check_cancel(cancel, "grasp planning")

        check_cancel(cancel, "grasp planning")
        pool = build_pool(self._design, objs, per_object=num_grasps, seed=seed, progress=after_object)
        self._pool_objects = {o.name: o for o in objs}
        self._pool = pool
        return pool

    @property
    def pool(self) -> GraspPool | None:
        """The last planned GraspPool (None before planning)."""
        return self._pool

    def grasp_view(self, index: int) -> GraspView:
        """What the 3-D view shows for grasp `index` of the pool (object frame = world, mm)."""
        pool = self._pool
        if pool is None or len(pool) == 0:
            raise StudioError("no grasps to show: plan grasps first")
        if not 0 <= index < len(pool):
            raise StudioError(f"grasp {index} does not exist; allowed: 0 to {len(pool) - 1}")
        design = design_of(pool.metadata.get("design"), self._design)
        name = pool.object_names[pool.object_index[index]]
        k = int(pool.num_contacts[index])
        return GraspView(
            index=index, object_name=name, object_mesh=self._pool_objects[name].mesh,
            world_T_gripper=np.asarray(pool.object_T_gripper[index]),
            poses=assemble(design, pool.q_final_rad[index]),
            contact_points_mm=np.asarray(pool.contact_points_mm[index, :k]),
            contact_normals=np.asarray(pool.contact_normals[index, :k]),
            volume=float(pool.volume[index]), epsilon=float(pool.epsilon[index]),
            force_closure=bool(pool.force_closure[index]))
