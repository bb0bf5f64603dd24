/**
 * The per-particle passes of one CompiledFIREIntegrator step on OpenCL and CUDA (CommonCompiledFIREKernel).
 * The host runs the scalar step rule (CompiledFIREStepRule) from the three sums of fireSums; every kernel skips
 * the massless particles (velm.w == 0). saved holds x before the last drift between steps, and within a step
 * the velocity before the forces are projected; posDelta is OpenMM's displacement for RATTLE on positions.
 */

DEVICE mixed4 loadFirePosition(GLOBAL const real4* RESTRICT posq, GLOBAL const real4* RESTRICT posqCorrection, int index) {
#ifdef USE_MIXED_PRECISION
    real4 pos1 = posq[index];
    real4 pos2 = posqCorrection[index];
    return make_mixed4(pos1.x+(mixed) pos2.x, pos1.y+(mixed) pos2.y, pos1.z+(mixed) pos2.z, pos1.w);
#else
    return posq[index];
#endif
}

DEVICE void storeFirePosition(GLOBAL real4* RESTRICT posq, GLOBAL real4* RESTRICT posqCorrection, int index, mixed4 pos) {
#ifdef USE_MIXED_PRECISION
    posq[index] = make_real4((real) pos.x, (real) pos.y, (real) pos.z, (real) pos.w);
    posqCorrection[index] = make_real4(pos.x-(real) pos.x, pos.y-(real) pos.y, pos.z-(real) pos.z, 0);
#else
    posq[index] = pos;
#endif
}

DEVICE mixed3 loadFireForce(GLOBAL const mm_long* RESTRICT force, int index) {
    const mixed scale = 1/(mixed) 0x100000000;
    return make_mixed3(scale*force[index], scale*force[index+PADDED_NUM_ATOMS], scale*force[index+2*PADDED_NUM_ATOMS]);
}

/** The uphill guard's undo: x <- saved, v <- 0. */
KERNEL void fireRestore(GLOBAL real4* RESTRICT posq, GLOBAL real4* RESTRICT posqCorrection, GLOBAL mixed4* RESTRICT velm,
        GLOBAL const mixed4* RESTRICT saved) {
    for (int index = GLOBAL_ID; index < NUM_ATOMS; index += GLOBAL_SIZE) {
        mixed4 velocity = velm[index];
        if (velocity.w != 0) {
            mixed4 pos = loadFirePosition(posq, posqCorrection, index);
            mixed4 old = saved[index];
            pos.x = old.x;
            pos.y = old.y;
            pos.z = old.z;
            storeFirePosition(posq, posqCorrection, index, pos);
            velm[index] = make_mixed4(0, 0, 0, velocity.w);
        }
    }
}

/** saved <- v; v <- f/m (to be projected like a velocity). */
KERNEL void fireAccelerate(GLOBAL mixed4* RESTRICT velm, GLOBAL mixed4* RESTRICT saved, GLOBAL const mm_long* RESTRICT force) {
    for (int index = GLOBAL_ID; index < NUM_ATOMS; index += GLOBAL_SIZE) {
        mixed4 velocity = velm[index];
        if (velocity.w != 0) {
            saved[index] = velocity;
            mixed3 f = loadFireForce(force, index);
            velm[index] = make_mixed4(f.x*velocity.w, f.y*velocity.w, f.z*velocity.w, velocity.w);
        }
    }
}

/**
 * One work group: P = sum m v.(saved + kick v), |saved + kick v|^2 and |m v|^2 over the DOFs, in sums[0..2].
 */
KERNEL void fireSums(GLOBAL const mixed4* RESTRICT velm, GLOBAL const mixed4* RESTRICT saved, GLOBAL mixed* RESTRICT sums, mixed kick) {
    LOCAL mixed power[FIRE_GROUP_SIZE];
    LOCAL mixed vNorm[FIRE_GROUP_SIZE];
    LOCAL mixed fNorm[FIRE_GROUP_SIZE];
    mixed p = 0, vv = 0, ff = 0;
    for (int index = LOCAL_ID; index < NUM_ATOMS; index += LOCAL_SIZE) {
        mixed4 velocity = velm[index];
        if (velocity.w != 0) {
            mixed4 old = saved[index];
            const mixed m = 1/velocity.w;
            const mixed3 kicked = make_mixed3(old.x+kick*velocity.x, old.y+kick*velocity.y, old.z+kick*velocity.z);
            const mixed3 projected = make_mixed3(m*velocity.x, m*velocity.y, m*velocity.z);
            p += projected.x*kicked.x + projected.y*kicked.y + projected.z*kicked.z;
            vv += kicked.x*kicked.x + kicked.y*kicked.y + kicked.z*kicked.z;
            ff += projected.x*projected.x + projected.y*projected.y + projected.z*projected.z;
        }
    }
    power[LOCAL_ID] = p;
    vNorm[LOCAL_ID] = vv;
    fNorm[LOCAL_ID] = ff;
    SYNC_THREADS;
    for (int offset = FIRE_GROUP_SIZE/2; offset > 0; offset /= 2) {
        if (LOCAL_ID < offset) {
            power[LOCAL_ID] += power[LOCAL_ID+offset];
            vNorm[LOCAL_ID] += vNorm[LOCAL_ID+offset];
            fNorm[LOCAL_ID] += fNorm[LOCAL_ID+offset];
        }
        SYNC_THREADS;
    }
    if (LOCAL_ID == 0) {
        sums[0] = power[0];
        sums[1] = vNorm[0];
        sums[2] = fNorm[0];
    }
}

/** FIRE 2.0 on P < 0: the step back posDelta = -stepBack (saved + kick v), to be constrained; v <- 0 after. */
KERNEL void fireStepBack(GLOBAL mixed4* RESTRICT velm, GLOBAL const mixed4* RESTRICT saved, GLOBAL mixed4* RESTRICT posDelta,
        mixed kick, mixed stepBack) {
    for (int index = GLOBAL_ID; index < NUM_ATOMS; index += GLOBAL_SIZE) {
        mixed4 velocity = velm[index];
        if (velocity.w != 0) {
            mixed4 old = saved[index];
            posDelta[index] = make_mixed4(-stepBack*(old.x+kick*velocity.x), -stepBack*(old.y+kick*velocity.y),
                                          -stepBack*(old.z+kick*velocity.z), 0);
        }
        else
            posDelta[index] = make_mixed4(0, 0, 0, 0);
    }
}

/**
 * Mixing and the first half kick, v <- keep (saved + kick v) + steer m v + halfStep f/m; saved <- x;
 * posDelta = dt v, to be constrained.
 */
KERNEL void fireMixAndKick(GLOBAL const real4* RESTRICT posq, GLOBAL const real4* RESTRICT posqCorrection, GLOBAL mixed4* RESTRICT velm,
        GLOBAL mixed4* RESTRICT saved, GLOBAL mixed4* RESTRICT posDelta, GLOBAL const mm_long* RESTRICT force,
        mixed kick, mixed keep, mixed steer, mixed halfStep, mixed dt) {
    for (int index = GLOBAL_ID; index < NUM_ATOMS; index += GLOBAL_SIZE) {
        mixed4 velocity = velm[index];
        if (velocity.w != 0) {
            mixed4 old = saved[index];
            const mixed m = 1/velocity.w;
            const mixed3 f = loadFireForce(force, index);
            const mixed steerMass = steer*m;
            velocity.x = keep*(old.x+kick*velocity.x) + steerMass*velocity.x + halfStep*f.x*velocity.w;
            velocity.y = keep*(old.y+kick*velocity.y) + steerMass*velocity.y + halfStep*f.y*velocity.w;
            velocity.z = keep*(old.z+kick*velocity.z) + steerMass*velocity.z + halfStep*f.z*velocity.w;
            velm[index] = velocity;
            saved[index] = loadFirePosition(posq, posqCorrection, index);
            posDelta[index] = make_mixed4(dt*velocity.x, dt*velocity.y, dt*velocity.z, 0);
        }
        else
            posDelta[index] = make_mixed4(0, 0, 0, 0);
    }
}

/** x += posDelta (constrained); after a drift v = posDelta/dt, after a step back v = 0. */
KERNEL void fireMove(GLOBAL real4* RESTRICT posq, GLOBAL real4* RESTRICT posqCorrection, GLOBAL mixed4* RESTRICT velm,
        GLOBAL const mixed4* RESTRICT posDelta, int drift, mixed dt) {
    for (int index = GLOBAL_ID; index < NUM_ATOMS; index += GLOBAL_SIZE) {
        mixed4 velocity = velm[index];
        if (velocity.w != 0) {
            mixed4 pos = loadFirePosition(posq, posqCorrection, index);
            mixed4 delta = posDelta[index];
            pos.x += delta.x;
            pos.y += delta.y;
            pos.z += delta.z;
            storeFirePosition(posq, posqCorrection, index, pos);
            if (drift)
                velm[index] = make_mixed4(delta.x/dt, delta.y/dt, delta.z/dt, velocity.w);
            else
                velm[index] = make_mixed4(0, 0, 0, velocity.w);
        }
    }
}
