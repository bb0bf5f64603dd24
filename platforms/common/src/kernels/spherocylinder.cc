/**
 * SpherocylinderForce on OpenCL and CUDA (OpenMM's ComputeContext dialect).
 *
 * It mirrors openmmapi/include/internal/SpherocylinderGeometry.h and
 * SpherocylinderContactFinder.cpp operation by operation, so that the energy
 * and the forces are those of the Reference platform.
 *
 * Defines set by CommonCalcSpherocylinderForceKernel (the scene):
 *   NUM_RODS, SAMPLES_PER_ROD, TABLE_MASK, PADDED_NUM_ATOMS, SPRING_CONSTANT,
 *   PARALLEL_SIN2, SPHERE_LENGTH2, SKIN, HALF_SKIN2, MAX_HALF_LENGTH,
 *   CELL_REACH, CHECK_BLOCK, REBUILD_EACH,
 *   USE_PERIODIC, TRICLINIC, USE_BAND (+ SIN2_THRESHOLD), USE_DAMPING (+ DAMPING),
 *   SINGLE_DIAMETER (+ DIAMETER), USE_SINGLE_GEOMETRY, EXTENDED_FORCES.
 * OpenMM defines USE_MIXED_PRECISION / USE_DOUBLE_PRECISION, real* and mixed*.
 *
 * Cap centres: each cap centre is w_a x_a + w_b x_b of two particles (the
 * real particles behind a TwoParticleAverageSite, with its weights in double;
 * a real cap centre is (x, x, 1, 0); any other virtual site is itself with
 * weight 1). The kernel places the caps itself from those particles and puts
 * its forces on them by the same weights, so OpenMM's virtual-site placement
 * (float weights in mixed precision) and its fixed-point hand-over of site
 * forces are not in the path; the virtual sites stay for output. Each rod is
 * held as an origin (its first cap's first particle, absolute) and the offset
 * of its centre from that origin, formed from differences of positions, so a
 * separation of two rods keeps its digits far from the coordinate origin.
 *
 * EXTENDED_FORCES: every force contribution goes to a private 64-bit
 * fixed-point word (units 2^-32) and its remainder to a second one (units
 * 2^-64); finishForces() adds each particle's sum, rounded once to 2^-32, to
 * OpenMM's buffer, instead of one rounding per contribution.
 *
 * Geometry type: separations, closest points and forces are evaluated in
 * `geom`. It is `real` in single and double precision and `mixed` (double) in
 * mixed precision, where absolute positions are posq + posqCorrection in
 * double, so that overlaps far below the single-precision resolution of the
 * absolute coordinates are resolved.
 */

#if defined(USE_MIXED_PRECISION) && !defined(USE_SINGLE_GEOMETRY)
typedef mixed geom;
typedef mixed3 geom3;
typedef mixed4 geom4;
typedef mixed2 geom2;
#define make_geom3 make_mixed3
#define make_geom4 make_mixed4
#else
typedef real geom;
typedef real3 geom3;
typedef real4 geom4;
typedef real2 geom2;
#define make_geom3 make_real3
#define make_geom4 make_real4
#endif

#ifdef __OPENCL_VERSION__
#define ATOMIC_EXCH_INT(p, v) atomic_xchg(p, v)
#define ATOMIC_INC_INT(p) atomic_add(p, 1)
#else
#define ATOMIC_EXCH_INT(p, v) atomicExch(p, v)
#define ATOMIC_INC_INT(p) atomicAdd(p, 1)
#endif

/** Slots of the flags array shared with the host. */
#define FLAG_REBUILD 0
#define FLAG_PAIR_COUNT 1
#define FLAG_LENGTH_EXCEEDED 2
#define FLAG_REBUILT 3
#define FLAG_NOT_FINITE 4
#define FLAG_BAD_ROD 5

#define BOX_ARGS mixed4 boxSize, mixed4 invBoxSize, mixed4 boxVecX, mixed4 boxVecY, mixed4 boxVecZ

/** The minimum image of a separation in OpenMM's reduced box (as SpherocylinderContactFinder does). */
DEVICE mixed3 minimumImage(mixed3 d, BOX_ARGS) {
#ifdef USE_PERIODIC
#ifdef TRICLINIC
    mixed scale3 = floor(d.z*invBoxSize.z+0.5f);
    d.x -= scale3*boxVecZ.x;
    d.y -= scale3*boxVecZ.y;
    d.z -= scale3*boxVecZ.z;
    mixed scale2 = floor(d.y*invBoxSize.y+0.5f);
    d.x -= scale2*boxVecY.x;
    d.y -= scale2*boxVecY.y;
    mixed scale1 = floor(d.x*invBoxSize.x+0.5f);
    d.x -= scale1*boxVecX.x;
#else
    d.x -= floor(d.x*invBoxSize.x+0.5f)*boxSize.x;
    d.y -= floor(d.y*invBoxSize.y+0.5f)*boxSize.y;
    d.z -= floor(d.z*invBoxSize.z+0.5f)*boxSize.z;
#endif
#endif
    return d;
}

DEVICE mixed3 loadPosition(GLOBAL const real4* RESTRICT posq, GLOBAL const real4* RESTRICT posqCorrection, int atom) {
    real4 p = posq[atom];
#ifdef USE_MIXED_PRECISION
    real4 c = posqCorrection[atom];
    return make_mixed3((mixed) p.x + (mixed) c.x, (mixed) p.y + (mixed) c.y, (mixed) p.z + (mixed) c.z);
#else
    return make_mixed3(p.x, p.y, p.z);
#endif
}

DEVICE geom clampGeom(geom v, geom lo, geom hi) {
    if (v < lo)
        return lo;
    if (hi < v)
        return hi;
    return v;
}

/**
 * Per rod: origin (mixed, absolute: the first particle of its first cap),
 * offset of the centre from it (mixed), centre (absolute, for the neighbour
 * list only), unit axis and half length, as Backbone<double> in
 * SpherocylinderGeometry.h. Flags a rebuild of the neighbour list when a cap
 * centre has moved more than half the skin since the last build, and flags
 * rods longer than the planned maximum.
 */
KERNEL void prepareRods(GLOBAL const real4* RESTRICT posq, GLOBAL const real4* RESTRICT posqCorrection,
        GLOBAL const int4* RESTRICT rodSources, GLOBAL const geom4* RESTRICT rodWeights,
        GLOBAL const geom2* RESTRICT rodWeightExcess, GLOBAL mixed4* RESTRICT rodOrigin,
        GLOBAL mixed4* RESTRICT rodOffset, GLOBAL mixed4* RESTRICT rodCentre, GLOBAL geom4* RESTRICT rodAxis,
        GLOBAL const mixed4* RESTRICT buildPositions, GLOBAL int* RESTRICT flags, GLOBAL mixed* RESTRICT rodMoved,
        int forceRebuild, BOX_ARGS) {
    if (GLOBAL_ID == 0 && forceRebuild)
        flags[FLAG_REBUILD] = 1;
    for (int rod = GLOBAL_ID; rod < NUM_RODS; rod += GLOBAL_SIZE) {
        int4 src = rodSources[rod];
        geom4 w = rodWeights[rod];
        mixed3 o = loadPosition(posq, posqCorrection, src.x);
        mixed3 xb = loadPosition(posq, posqCorrection, src.y);
        mixed3 xc = loadPosition(posq, posqCorrection, src.z);
        mixed3 xd = loadPosition(posq, posqCorrection, src.w);
        if (!(isfinite(o.x) && isfinite(o.y) && isfinite(o.z) && isfinite(xb.x) && isfinite(xb.y) && isfinite(xb.z) &&
              isfinite(xc.x) && isfinite(xc.y) && isfinite(xc.z) && isfinite(xd.x) && isfinite(xd.y) && isfinite(xd.z))) {
            flags[FLAG_NOT_FINITE] = 1;
            flags[FLAG_BAD_ROD] = rod;
            o = make_mixed3(0, 0, 0);
            xb = o;
            xc = o;
            xd = o;
        }
        // Cap centres relative to the origin: p - o = (w_a + w_b - 1) o + w_b (x_b - o), and likewise q - o.
        // The excess w_a + w_b - 1 is 0 for an affine average (the host sets it to 0 within rounding).
        geom2 excess = rodWeightExcess[rod];
        mixed3 pOff = o*(mixed) excess.x + (xb-o)*(mixed) w.y;
        mixed3 qOff = o*(mixed) excess.y + (xc-o)*(mixed) w.z + (xd-o)*(mixed) w.w;
        mixed3 e = minimumImage(qOff-pOff, boxSize, invBoxSize, boxVecX, boxVecY, boxVecZ);
        mixed length2 = dot(e, e);
        mixed3 offset = pOff+e*0.5f;
        geom4 axis;
        if (length2 > SPHERE_LENGTH2) {
            mixed length = sqrt(length2);
            mixed3 u = e*(1/length);
            axis = make_geom4((geom) u.x, (geom) u.y, (geom) u.z, (geom) (length*0.5f));
        }
        else
            axis = make_geom4(1, 0, 0, 0);
        rodOrigin[rod] = make_mixed4(o.x, o.y, o.z, 0);
        rodOffset[rod] = make_mixed4(offset.x, offset.y, offset.z, 0);
        mixed3 centre = o+offset;
        rodCentre[rod] = make_mixed4(centre.x, centre.y, centre.z, 0);
        rodAxis[rod] = axis;
        if (axis.w > MAX_HALF_LENGTH)
            flags[FLAG_LENGTH_EXCEEDED] = 1;
        mixed3 p = o+pOff, q = p+e;
        mixed4 p0 = buildPositions[2*rod], q0 = buildPositions[2*rod+1];
        mixed3 dp = p-make_mixed3(p0.x, p0.y, p0.z), dq = q-make_mixed3(q0.x, q0.y, q0.z);
        mixed moved2 = max(dot(dp, dp), dot(dq, dq));
#ifdef REBUILD_EACH
        if (moved2 > HALF_SKIN2)
            flags[FLAG_REBUILD] = 1;
#else
        // Every point of a backbone moves at most as far as one of its caps (it interpolates them).
        rodMoved[rod] = sqrt(moved2);
#endif
    }
}

#ifndef REBUILD_EACH
/**
 * One thread block: flags a rebuild when the two largest displacements of
 * rods since the last build add up to more than the skin. A pair of rods
 * unlisted at the build was more than d_ij + SKIN apart; their closest
 * distance has since shrunk by at most the sum of their displacements, so no
 * contact can be missing while that sum, at most the two largest, is within
 * the skin. (Every rod more than SKIN/2 from its place, the classic test, is
 * the special case of two equal displacements.)
 */
KERNEL void checkDisplacements(GLOBAL const mixed* RESTRICT rodMoved, GLOBAL int* RESTRICT flags) {
    LOCAL mixed first[CHECK_BLOCK];
    LOCAL mixed second[CHECK_BLOCK];
    mixed a = 0, b = 0;  // the largest and second largest of this thread's rods
    for (int rod = LOCAL_ID; rod < NUM_RODS; rod += CHECK_BLOCK) {
        mixed m = rodMoved[rod];
        if (m > a) {
            b = a;
            a = m;
        }
        else if (m > b)
            b = m;
    }
    first[LOCAL_ID] = a;
    second[LOCAL_ID] = b;
    SYNC_THREADS;
    for (int step = CHECK_BLOCK/2; step > 0; step /= 2) {
        if (LOCAL_ID < step) {
            mixed a2 = first[LOCAL_ID+step], b2 = second[LOCAL_ID+step];
            mixed a1 = first[LOCAL_ID], b1 = second[LOCAL_ID];
            first[LOCAL_ID] = max(a1, a2);
            second[LOCAL_ID] = max(min(a1, a2), max(b1, b2));
        }
        SYNC_THREADS;
    }
    if (LOCAL_ID == 0 && !(first[0]+second[0] <= (mixed) SKIN))
        flags[FLAG_REBUILD] = 1;
}
#endif

/*
 * The neighbour list. Every rod is sampled at SAMPLES_PER_ROD points spread
 * evenly along its backbone, at most `spacing` apart; the samples are put into
 * a grid of cells at least (d_max + skin + spacing) / CELL_REACH wide, stored
 * in a table (densely when periodic and it fits, else hashed); the samples
 * are sorted by table slot (a count, a prefix sum
 * and a scatter), so that a cell's samples, cell and position, lie together. Two backbones
 * within d_ij + skin have samples, the ones nearest their closest points,
 * within CELL_REACH cells of each other along each direction; each pair is
 * recorded once, from that canonical pair of samples. The work per rebuild is
 * linear in the number of rods for a uniform packing.
 */

/**
 * The table slot of a cell: with numCells.w set (a periodic grid that fits the
 * table) the cell's index in the grid, x fastest, so that neighbouring cells
 * and their samples lie near each other; otherwise a hash.
 */
DEVICE unsigned int hashCell(int x, int y, int z, int4 numCells) {
    if (numCells.w != 0)
        return (unsigned int) (x+numCells.x*(y+numCells.y*z));
    return (((unsigned int) x)*73856093u ^ ((unsigned int) y)*19349663u ^ ((unsigned int) z)*83492791u) & TABLE_MASK;
}

/**
 * Integer cell coordinates of a point (wrapped into the box when periodic);
 * *wrapped is the point moved by the same lattice vector into the box (the
 * point itself when not periodic).
 */
DEVICE int4 cellOf(mixed3 pos, int4 numCells, mixed cellWidth, mixed3* wrapped, BOX_ARGS) {
#ifdef USE_PERIODIC
    mixed fc = pos.z*invBoxSize.z;
    mixed fb = (pos.y-fc*boxVecZ.y)*invBoxSize.y;
    mixed fa = (pos.x-fc*boxVecZ.x-fb*boxVecY.x)*invBoxSize.x;
    mixed na = floor(fa), nb = floor(fb), nc = floor(fc);
    *wrapped = make_mixed3(pos.x-na*boxVecX.x-nb*boxVecY.x-nc*boxVecZ.x, pos.y-nb*boxVecY.y-nc*boxVecZ.y, pos.z-nc*boxVecZ.z);
    fa -= na;
    fb -= nb;
    fc -= nc;
    int4 c = make_int4((int) (fa*numCells.x), (int) (fb*numCells.y), (int) (fc*numCells.z), 0);
    c.x = min(max(c.x, 0), numCells.x-1);
    c.y = min(max(c.y, 0), numCells.y-1);
    c.z = min(max(c.z, 0), numCells.z-1);
    return c;
#else
    *wrapped = pos;
    mixed limit = 1.0e9f;
    mixed x = floor(pos.x/cellWidth), y = floor(pos.y/cellWidth), z = floor(pos.z/cellWidth);
    return make_int4((int) min(max(x, -limit), limit), (int) min(max(y, -limit), limit), (int) min(max(z, -limit), limit), 0);
#endif
}

DEVICE mixed3 samplePosition(mixed4 centre, geom4 axis, int k) {
    geom s = (SAMPLES_PER_ROD > 1 ? -axis.w + 2*axis.w*k/(geom) (SAMPLES_PER_ROD > 1 ? SAMPLES_PER_ROD-1 : 1) : 0);
    return make_mixed3(centre.x + (mixed) (axis.x*s), centre.y + (mixed) (axis.y*s), centre.z + (mixed) (axis.z*s));
}

KERNEL void clearCells(GLOBAL int* RESTRICT cellCount, GLOBAL int* RESTRICT flags) {
    if (flags[FLAG_REBUILD] == 0)
        return;
    for (int i = GLOBAL_ID; i <= TABLE_MASK; i += GLOBAL_SIZE)
        cellCount[i] = 0;
    if (GLOBAL_ID == 0)
        flags[FLAG_PAIR_COUNT] = 0;
}

KERNEL void assignSamples(GLOBAL const mixed4* RESTRICT rodCentre, GLOBAL const geom4* RESTRICT rodAxis,
        GLOBAL mixed4* RESTRICT buildPositions, GLOBAL int* RESTRICT cellCount, GLOBAL int* RESTRICT sampleRank,
        GLOBAL int4* RESTRICT sampleCell, GLOBAL mixed4* RESTRICT samplePos, GLOBAL const int* RESTRICT flags,
        int4 numCells, mixed cellWidth, BOX_ARGS) {
    if (flags[FLAG_REBUILD] == 0)
        return;
    for (int sample = GLOBAL_ID; sample < NUM_RODS*SAMPLES_PER_ROD; sample += GLOBAL_SIZE) {
        int rod = sample/SAMPLES_PER_ROD, k = sample-rod*SAMPLES_PER_ROD;
        mixed3 pos = samplePosition(rodCentre[rod], rodAxis[rod], k);
        mixed3 wrapped;
        int4 cell = cellOf(pos, numCells, cellWidth, &wrapped, boxSize, invBoxSize, boxVecX, boxVecY, boxVecZ);
        cell.w = rod;
        sampleCell[sample] = cell;
        samplePos[sample] = make_mixed4(wrapped.x, wrapped.y, wrapped.z, (mixed) k);
        sampleRank[sample] = ATOMIC_INC_INT(&cellCount[hashCell(cell.x, cell.y, cell.z, numCells)]);
        if (k == 0) {
            // The cap centres at this build (as prepareRods compares them).
            mixed4 c = rodCentre[rod];
            geom4 a = rodAxis[rod];
            mixed3 halfAxis = make_mixed3((mixed) (a.x*a.w), (mixed) (a.y*a.w), (mixed) (a.z*a.w));
            buildPositions[2*rod] = make_mixed4(c.x-halfAxis.x, c.y-halfAxis.y, c.z-halfAxis.z, 0);
            buildPositions[2*rod+1] = make_mixed4(c.x+halfAxis.x, c.y+halfAxis.y, c.z+halfAxis.z, 0);
        }
    }
}

/**
 * One thread block: cellStart = the exclusive prefix sum of cellCount over the
 * hash table, so that the samples of a table slot lie together from there.
 */
KERNEL void scanCells(GLOBAL const int* RESTRICT cellCount, GLOBAL int* RESTRICT cellStart, GLOBAL const int* RESTRICT flags) {
    LOCAL int partial[SCAN_BLOCK];
    if (flags[FLAG_REBUILD] == 0)
        return;  // the same for every thread of the block
    const int chunk = (TABLE_MASK+1)/SCAN_BLOCK;
    int first = LOCAL_ID*chunk, sum = 0;
    for (int i = first; i < first+chunk; i++)
        sum += cellCount[i];
    partial[LOCAL_ID] = sum;
    SYNC_THREADS;
    if (LOCAL_ID == 0) {
        int running = 0;
        for (int k = 0; k < SCAN_BLOCK; k++) {
            int value = partial[k];
            partial[k] = running;
            running += value;
        }
    }
    SYNC_THREADS;
    int running = partial[LOCAL_ID];
    for (int i = first; i < first+chunk; i++) {
        cellStart[i] = running;
        running += cellCount[i];
    }
}

/** Put each sample's cell (w: its rod) and position (w: its index along the rod) at its place in slot order. */
KERNEL void scatterSamples(GLOBAL const int4* RESTRICT sampleCell, GLOBAL const mixed4* RESTRICT samplePos,
        GLOBAL const int* RESTRICT sampleRank, GLOBAL const int* RESTRICT cellStart, GLOBAL int4* RESTRICT sortedCell,
        GLOBAL mixed4* RESTRICT sortedPos, GLOBAL const int* RESTRICT flags, int4 numCells) {
    if (flags[FLAG_REBUILD] == 0)
        return;
    for (int sample = GLOBAL_ID; sample < NUM_RODS*SAMPLES_PER_ROD; sample += GLOBAL_SIZE) {
        int4 cell = sampleCell[sample];
        int index = cellStart[hashCell(cell.x, cell.y, cell.z, numCells)]+sampleRank[sample];
        sortedCell[index] = cell;
        sortedPos[index] = samplePos[sample];
    }
}

/**
 * sin^2 of the angle between the unit axes, |u_i x u_j|^2 as in
 * SpherocylinderGeometry.h: it keeps its digits for nearly parallel axes,
 * where 1 - b^2 cancels. (For unit vectors both have the same gradient, so the
 * band's chain rule below differentiates it as 1 - b^2.)
 */
DEVICE geom sine2(geom3 ui, geom3 uj, geom b) {
    geom3 n = cross(ui, uj);
    return dot(n, n);
}

/** The true closest point of two backbones (PairGeometry::closestPoint). */
DEVICE void closestPoint(geom b, geom c, geom e, geom hi, geom hj, geom sin2, geom* s, geom* t) {
    if (!(hi > 0)) {
        *s = 0;
        *t = clampGeom(e, -hj, hj);
        return;
    }
    if (!(hj > 0)) {
        *t = 0;
        *s = clampGeom(-c, -hi, hi);
        return;
    }
    geom sc = (sin2 > PARALLEL_SIN2 ? clampGeom((b*e-c)/sin2, -hi, hi) : 0);
    geom tc = sc*b+e;
    if (tc < -hj || hj < tc) {
        tc = clampGeom(tc, -hj, hj);
        sc = clampGeom(tc*b-c, -hi, hi);
    }
    *s = sc;
    *t = tc;
}

#ifdef SINGLE_DIAMETER
#define CONTACT_DISTANCE(i, j) ((geom) DIAMETER)
#else
#define CONTACT_DISTANCE(i, j) ((geom) 0.5f*(rodDiameter[i]+rodDiameter[j]))
#endif

/**
 * How far a rod's closest point to another can lie from its nearest sample
 * along the axis: half the spacing of its samples (half the rod's length
 * with one sample), with a relative margin for rounding.
 */
DEVICE geom sampleHalfSpacing(geom halfLength) {
    return (SAMPLES_PER_ROD > 1 ? halfLength/(geom) (SAMPLES_PER_ROD > 1 ? SAMPLES_PER_ROD-1 : 1) : halfLength)*(geom) (1+1e-4f);
}

/**
 * A necessary condition, from the two samples and the two axes only, for a
 * pair of rods to be recorded from this pair of samples (before the exact
 * test). If it is, the closest points P = p_a + u_a alpha and Q = p_b + u_b beta
 * lie within halfSpacingA and halfSpacingB of the samples p_a, p_b along the
 * axes and w = P - Q has |w| <= reach, so delta = p_a - p_b = w - u_a alpha +
 * u_b beta has |delta.(u_a x u_b)| <= reach |u_a x u_b| (alpha and beta drop
 * out) and |delta.u_a| <= reach + |alpha| + |b| |beta|, and likewise along u_b.
 * The bounds get a margin of 5e-4 reach + 1e-6 for rounding; they are the same
 * with a and b swapped, so the pair's two orders agree.
 */
DEVICE bool canBeCanonical(geom3 delta, geom3 ua, geom3 ub, geom halfSpacingA, geom halfSpacingB, geom reach) {
    geom slack = reach*(geom) 5e-4f+(geom) 1e-6f;
    geom r = reach+slack;
    geom b = fabs(dot(ua, ub));
    if (fabs(dot(delta, ua)) > r+halfSpacingA+b*halfSpacingB || fabs(dot(delta, ub)) > r+halfSpacingB+b*halfSpacingA)
        return false;
    geom3 n = cross(ua, ub);
    geom normal = dot(delta, n);
    return !(normal*normal > r*r*dot(n, n));
}

/**
 * Candidates are the samples in the cells within CELL_REACH cells of a
 * sample's own (the cells are at least the search radius / CELL_REACH wide).
 * With halfShell (every periodic direction has at least 2 CELL_REACH + 1
 * cells, so that no two offsets name the same cell) each pair of samples is
 * looked at once: from the sample whose cell comes first in the half of the
 * offsets taken, or, in one cell, from the later in slot order. Otherwise all
 * offsets are taken (each distinct cell once) and a pair is looked at from
 * the sample of its lower rod. Either way the exact test and the canonical
 * samples are evaluated for the pair ordered (lower rod, higher rod), so that
 * every sample pair of two rods agrees on them.
 */
KERNEL void findPairs(GLOBAL const mixed4* RESTRICT rodCentre, GLOBAL const geom4* RESTRICT rodAxis,
#ifndef SINGLE_DIAMETER
        GLOBAL const geom* RESTRICT rodDiameter,
#endif
        GLOBAL const int* RESTRICT cellCount, GLOBAL const int* RESTRICT cellStart, GLOBAL const int4* RESTRICT sortedCell,
        GLOBAL const mixed4* RESTRICT sortedPos, GLOBAL int2* RESTRICT pairs, int maxPairs, GLOBAL int* RESTRICT flags,
        int4 numCells, mixed cellWidth, mixed prefilter2, int halfShell, BOX_ARGS) {
    if (flags[FLAG_REBUILD] == 0)
        return;
    for (int index = GLOBAL_ID; index < NUM_RODS*SAMPLES_PER_ROD; index += GLOBAL_SIZE) {
        int4 cell = sortedCell[index];
        int self = cell.w;
        mixed4 selfPos4 = sortedPos[index];
        int selfK = (int) selfPos4.w;
        mixed3 posSelf = make_mixed3(selfPos4.x, selfPos4.y, selfPos4.z);
        mixed4 selfCentre = rodCentre[self];
        geom4 selfAxis = rodAxis[self];
        geom3 uSelf = make_geom3(selfAxis.x, selfAxis.y, selfAxis.z);
        geom selfHalfSpacing = sampleHalfSpacing(selfAxis.w);
        int lower[3], upper[3];
#ifdef USE_PERIODIC
        // With at most 2 CELL_REACH cells along a direction, every cell of it is taken once.
        int counts[3] = {numCells.x, numCells.y, numCells.z};
        for (int k = 0; k < 3; k++) {
            lower[k] = (counts[k] > 2*CELL_REACH ? -CELL_REACH : 0);
            upper[k] = (counts[k] > 2*CELL_REACH ? CELL_REACH : counts[k]-1);
        }
#else
        for (int k = 0; k < 3; k++) {
            lower[k] = -CELL_REACH;
            upper[k] = CELL_REACH;
        }
#endif
        if (halfShell)
            lower[2] = 0;
        // rowMode (the half shell of a dense grid): the cells x-CELL_REACH ... x+CELL_REACH of a row of the grid
        // are neighbours in the table, so their samples are one run of the sorted samples (split where the row
        // crosses the box face), and a pair within one cell is looked at from the earlier sample.
        bool rowMode = (halfShell && numCells.w != 0);
        for (int dz = lower[2]; dz <= upper[2]; dz++)
            for (int dy = (halfShell && dz == 0 ? 0 : lower[1]); dy <= upper[1]; dy++) {
                bool ownRow = (dy == 0 && dz == 0);
                int y = cell.y+dy, z = cell.z+dz;
                // In the half shell, the image of a sample of cell (x, y, z) next to this one is its wrapped
                // position plus the lattice vector by which the offset left the box: self - that = posShifted.
                mixed3 rowShifted = posSelf;
#ifdef USE_PERIODIC
                int wy = (y < 0 ? -1 : (y >= numCells.y ? 1 : 0));
                int wz = (z < 0 ? -1 : (z >= numCells.z ? 1 : 0));
                rowShifted.x -= wy*boxVecY.x+wz*boxVecZ.x;
                rowShifted.y -= wy*boxVecY.y+wz*boxVecZ.y;
                rowShifted.z -= wz*boxVecZ.z;
                y -= wy*numCells.y;
                z -= wz*numCells.z;
#endif
                int dxLow = (halfShell && ownRow ? 0 : lower[0]);
                int pieces = (rowMode ? 3 : upper[0]-dxLow+1);
                for (int piece = 0; piece < pieces; piece++) {
                    // Cells x0 ... x1 (unwrapped), all across the same face (wx) of the box.
                    int x0, x1, wx = 0;
                    if (rowMode) {
                        int xa = cell.x+dxLow, xb = cell.x+upper[0];
                        x0 = (piece == 0 ? xa : (piece == 1 ? max(xa, 0) : max(xa, numCells.x)));
                        x1 = (piece == 0 ? min(xb, -1) : (piece == 1 ? min(xb, numCells.x-1) : xb));
                        wx = piece-1;
                        if (x0 > x1)
                            continue;
                    }
                    else {
                        x0 = x1 = cell.x+dxLow+piece;
#ifdef USE_PERIODIC
                        wx = (x0 < 0 ? -1 : (x0 >= numCells.x ? 1 : 0));
#endif
                    }
                    mixed3 posShifted = rowShifted;
#ifdef USE_PERIODIC
                    posShifted.x -= wx*boxVecX.x;
#endif
                    int x = x0-wx*numCells.x;
                    unsigned int slot = hashCell(x, y, z, numCells);
                    int begin = cellStart[slot], end = begin+cellCount[slot];
                    if (rowMode) {
                        unsigned int lastSlot = hashCell(x1-wx*numCells.x, y, z, numCells);
                        end = cellStart[lastSlot]+cellCount[lastSlot];
                        if (ownRow && x0 == cell.x)
                            begin = index+1;  // the own cell's later samples, then the next cells
                    }
                    else if (halfShell && ownRow && piece == 0)
                        end = index;  // in the half shell, a pair of samples in one cell is looked at from the later one
                    for (int other = begin; other < end; other++) {
                        int4 otherCell = sortedCell[other];
                        int rodOther = otherCell.w;
                        if (rodOther == self || (!rowMode && (otherCell.x != x || otherCell.y != y || otherCell.z != z)))
                            continue;
                        if (!halfShell && rodOther < self)
                            continue;
                        mixed4 otherPos4 = sortedPos[other];
                        mixed3 delta = posShifted-make_mixed3(otherPos4.x, otherPos4.y, otherPos4.z);
                        if (!halfShell)
                            delta = minimumImage(delta, boxSize, invBoxSize, boxVecX, boxVecY, boxVecZ);
                        if (dot(delta, delta) > prefilter2)
                            continue;
                        // The pair as (i, j), i < j.
                        int i = min(self, rodOther), j = max(self, rodOther);
                        geom4 otherAxis = rodAxis[rodOther];
                        geom reach = CONTACT_DISTANCE(i, j)+(geom) SKIN;
                        // (Only in the half shell: there the box is more than 2 radii wide, so delta is the
                        // separation of the samples in the image of the pair's closest approach.)
                        if (halfShell && !canBeCanonical(make_geom3((geom) delta.x, (geom) delta.y, (geom) delta.z), uSelf,
                                make_geom3(otherAxis.x, otherAxis.y, otherAxis.z), selfHalfSpacing,
                                sampleHalfSpacing(otherAxis.w), reach))
                            continue;
                        int otherK = (int) otherPos4.w;
                        // The samples ki and kj of the pair (i, j).
                        int ki = (i == self ? selfK : otherK), kj = (i == self ? otherK : selfK);
                        mixed4 otherCentre = rodCentre[rodOther];
                        mixed4 ci = (i == self ? selfCentre : otherCentre), cj = (i == self ? otherCentre : selfCentre);
                        geom4 ai = (i == self ? selfAxis : otherAxis), aj = (i == self ? otherAxis : selfAxis);
                        // The exact test: the true closest approach, in the centres' minimum image.
                        mixed3 dm = minimumImage(make_mixed3(ci.x-cj.x, ci.y-cj.y, ci.z-cj.z), boxSize, invBoxSize, boxVecX, boxVecY, boxVecZ);
                        geom3 D = make_geom3((geom) dm.x, (geom) dm.y, (geom) dm.z);
                        geom3 ui = make_geom3(ai.x, ai.y, ai.z), uj = make_geom3(aj.x, aj.y, aj.z);
                        geom b = dot(ui, uj), c = dot(ui, D), e = dot(uj, D);
                        geom s, t;
                        closestPoint(b, c, e, ai.w, aj.w, sine2(ui, uj, b), &s, &t);
                        geom3 r = D+ui*s-uj*t;
                        if (dot(r, r) > reach*reach)
                            continue;
                        // Record the pair only from the samples nearest its closest point.
                        int canonicalI = 0, canonicalJ = 0;
                        if (SAMPLES_PER_ROD > 1 && ai.w > 0)
                            canonicalI = min(SAMPLES_PER_ROD-1, max(0, (int) floor((s+ai.w)*(SAMPLES_PER_ROD-1)/(2*ai.w)+0.5f)));
                        if (SAMPLES_PER_ROD > 1 && aj.w > 0)
                            canonicalJ = min(SAMPLES_PER_ROD-1, max(0, (int) floor((t+aj.w)*(SAMPLES_PER_ROD-1)/(2*aj.w)+0.5f)));
                        if (canonicalI != ki || canonicalJ != kj)
                            continue;
                        int pairIndex = ATOMIC_INC_INT(&flags[FLAG_PAIR_COUNT]);
                        if (pairIndex < maxPairs)
                            pairs[pairIndex] = make_int2(i, j);
                    }
                }
            }
    }
}

KERNEL void finishBuild(GLOBAL int* RESTRICT flags) {
    if (GLOBAL_ID == 0) {
        flags[FLAG_REBUILT] = flags[FLAG_REBUILD];
        flags[FLAG_REBUILD] = 0;
    }
}

#ifdef USE_BAND
/*
 * Inside the near-parallel band the contact location (s, t) is a function of
 * the five scalars y = (b, c, e, h_i, h_j); it is evaluated here with forward
 * derivatives with respect to those five (the same branches as
 * PairGeometry<ForwardDual<12>>), and the chain rule through y(x) to the 12
 * cap-centre coordinates is done by hand in pairForce().
 */
typedef struct {
    geom v;
    geom d[5];
} Dual5;

DEVICE Dual5 dualConstant(geom v) {
    Dual5 r;
    r.v = v;
    for (int k = 0; k < 5; k++)
        r.d[k] = 0;
    return r;
}

DEVICE Dual5 dualVariable(geom v, int index) {
    Dual5 r = dualConstant(v);
    r.d[index] = 1;
    return r;
}

DEVICE Dual5 dualAdd(Dual5 a, Dual5 b) {
    a.v += b.v;
    for (int k = 0; k < 5; k++)
        a.d[k] += b.d[k];
    return a;
}

DEVICE Dual5 dualSub(Dual5 a, Dual5 b) {
    a.v -= b.v;
    for (int k = 0; k < 5; k++)
        a.d[k] -= b.d[k];
    return a;
}

DEVICE Dual5 dualMul(Dual5 a, Dual5 b) {
    for (int k = 0; k < 5; k++)
        a.d[k] = a.d[k]*b.v + a.v*b.d[k];
    a.v *= b.v;
    return a;
}

DEVICE Dual5 dualDiv(Dual5 a, Dual5 b) {
    geom inv = 1/b.v;
    geom q = a.v*inv;
    for (int k = 0; k < 5; k++)
        a.d[k] = (a.d[k]-q*b.d[k])*inv;
    a.v = q;
    return a;
}

DEVICE Dual5 dualScale(Dual5 a, geom c) {
    a.v *= c;
    for (int k = 0; k < 5; k++)
        a.d[k] *= c;
    return a;
}

DEVICE Dual5 dualClamp(Dual5 v, Dual5 lo, Dual5 hi) {
    if (v.v < lo.v)
        return lo;
    if (hi.v < v.v)
        return hi;
    return v;
}

DEVICE Dual5 dualMax(Dual5 a, Dual5 b) {
    return (a.v < b.v ? b : a);
}

DEVICE Dual5 dualMin(Dual5 a, Dual5 b) {
    return (b.v < a.v ? b : a);
}

/** PairGeometry::overlapCentre. */
DEVICE Dual5 dualOverlapCentre(Dual5 centre, Dual5 extent, Dual5 h) {
    Dual5 lower = dualMax(dualScale(h, -1), dualSub(centre, extent));
    Dual5 upper = dualMin(h, dualAdd(centre, extent));
    return dualClamp(dualScale(dualAdd(lower, upper), 0.5f), dualScale(h, -1), h);
}

/** The interpolated contact location in the band, with derivatives along (b, c, e, h_i, h_j). */
DEVICE void bandLocation(geom bv, geom cv, geom ev, geom hiv, geom hjv, geom sin2v, Dual5* sOut, Dual5* tOut) {
    Dual5 b = dualVariable(bv, 0), c = dualVariable(cv, 1), e = dualVariable(ev, 2);
    Dual5 hi = dualVariable(hiv, 3), hj = dualVariable(hjv, 4);
    Dual5 one = dualConstant(1);
    Dual5 sin2 = dualSub(one, dualMul(b, b));
    sin2.v = sin2v;
    Dual5 sc = dualConstant(0);
    if (sin2.v > PARALLEL_SIN2)
        sc = dualClamp(dualDiv(dualSub(dualMul(b, e), c), sin2), dualScale(hi, -1), hi);
    Dual5 tc = dualAdd(dualMul(sc, b), e);
    if (tc.v < -hj.v || hj.v < tc.v) {
        tc = dualClamp(tc, dualScale(hj, -1), hj);
        sc = dualClamp(dualSub(dualMul(tc, b), c), dualScale(hi, -1), hi);
    }
    Dual5 x = dualScale(sin2, (geom) (1.0/SIN2_THRESHOLD));
    Dual5 lambda = dualMul(dualMul(x, x), dualSub(dualConstant(3), dualScale(x, 2)));
    Dual5 absB = (b.v < 0 ? dualScale(b, -1) : b);
    Dual5 sCentre = dualOverlapCentre(dualScale(c, -1), dualMul(hj, absB), hi);
    Dual5 tCentre = dualOverlapCentre(e, dualMul(hi, absB), hj);
    Dual5 rest = dualSub(one, lambda);
    *sOut = dualAdd(dualMul(lambda, sc), dualMul(rest, sCentre));
    *tOut = dualAdd(dualMul(lambda, tc), dualMul(rest, tCentre));
}
#endif

/** A unit normal for rods that cross at distance zero (crossingNormal in the contact finder). */
DEVICE geom3 crossingNormal(geom3 ui, geom3 uj) {
    geom3 n = cross(ui, uj);
    geom n2 = dot(n, n);
    if (n2 > (geom) 1e-20f)
        return n*(1/sqrt(n2));
    geom3 trial = (fabs(ui.x) < (geom) 0.9f ? make_geom3(1, 0, 0) : make_geom3(0, 1, 0));
    n = cross(ui, trial);
    return n*(1/sqrt(dot(n, n)));
}

#ifdef EXTENDED_FORCES
#define LOW_ARG , GLOBAL mm_ulong* RESTRICT lowBuffer
#define LOW_PASS , lowBuffer
DEVICE void addComponent(GLOBAL mm_ulong* RESTRICT forceBuffer, GLOBAL mm_ulong* RESTRICT lowBuffer, int index, geom f) {
    geom scaled = f*(geom) 0x100000000;
    geom high = rint(scaled);
    ATOMIC_ADD(&forceBuffer[index], (mm_ulong) ((mm_long) high));
    geom rest = (scaled-high)*(geom) 0x100000000;  // exact: |scaled - high| <= 1/2
    if (rest != 0)
        ATOMIC_ADD(&lowBuffer[index], (mm_ulong) ((mm_long) rint(rest)));
}
#else
#define LOW_ARG
#define LOW_PASS
DEVICE void addComponent(GLOBAL mm_ulong* RESTRICT forceBuffer, int index, geom f) {
    ATOMIC_ADD(&forceBuffer[index], (mm_ulong) ((mm_long) rint(f*(geom) 0x100000000)));
}
#endif

DEVICE void addForce(GLOBAL mm_ulong* RESTRICT forceBuffer LOW_ARG, int atom, geom3 f) {
    addComponent(forceBuffer LOW_PASS, atom, f.x);
    addComponent(forceBuffer LOW_PASS, atom+PADDED_NUM_ATOMS, f.y);
    addComponent(forceBuffer LOW_PASS, atom+2*PADDED_NUM_ATOMS, f.z);
}

/**
 * The forces on a rod's two cap centres, handed to the particles they are
 * placed from (the lever rule of the site weights). When both caps come from
 * the same two particles (add_rods), the two particles get one sum each.
 */
DEVICE void addRodForces(GLOBAL mm_ulong* RESTRICT forceBuffer LOW_ARG, int4 src, geom4 w, geom3 fp, geom3 fq) {
    if (src.x == src.z && src.y == src.w) {
        geom3 fa = fp*w.x+fq*w.z, fb = fp*w.y+fq*w.w;
        if (src.x == src.y)
            addForce(forceBuffer LOW_PASS, src.x, fa+fb);
        else {
            addForce(forceBuffer LOW_PASS, src.x, fa);
            addForce(forceBuffer LOW_PASS, src.y, fb);
        }
        return;
    }
    if (src.x == src.y)
        addForce(forceBuffer LOW_PASS, src.x, fp*(w.x+w.y));
    else {
        addForce(forceBuffer LOW_PASS, src.x, fp*w.x);
        addForce(forceBuffer LOW_PASS, src.y, fp*w.y);
    }
    if (src.z == src.w)
        addForce(forceBuffer LOW_PASS, src.z, fq*(w.z+w.w));
    else {
        addForce(forceBuffer LOW_PASS, src.z, fq*w.z);
        addForce(forceBuffer LOW_PASS, src.w, fq*w.w);
    }
}

/** Add f_a D_b to virial[3a+b]: one contact's share of the virial tensor W = sum f l^T. */
DEVICE void addPairVirial(mixed* virial, geom3 f, geom3 D) {
    mixed fa[3] = {(mixed) f.x, (mixed) f.y, (mixed) f.z};
    mixed Db[3] = {(mixed) D.x, (mixed) D.y, (mixed) D.z};
    for (int a = 0; a < 3; a++)
        for (int b = 0; b < 3; b++)
            virial[3*a+b] += fa[a]*Db[b];
}

/** Store a thread's virial sum in its slot of the virial buffer (the host adds the slots up). */
DEVICE void storeVirial(GLOBAL mixed* RESTRICT virialBuffer, const mixed* virial) {
    for (int k = 0; k < 9; k++)
        virialBuffer[9*GLOBAL_ID+k] = virial[k];
}

/** The component of v normal to the unit vector u. */
DEVICE geom3 project(geom3 u, geom3 v) {
    return v-u*dot(u, v);
}

#ifdef USE_DAMPING
DEVICE geom3 capVelocity(GLOBAL const mixed4* RESTRICT velm, int particle1, int particle2, geom weight1, geom weight2) {
    mixed4 v1 = velm[particle1], v2 = velm[particle2];
    return make_geom3((geom) v1.x*weight1 + (geom) v2.x*weight2, (geom) v1.y*weight1 + (geom) v2.y*weight2,
                      (geom) v1.z*weight1 + (geom) v2.z*weight2);
}
#endif

/**
 * One pair of rods: returns the energy, adds the forces on the four cap
 * centres. Outside the band the force is k delta r_hat at the contact, shared
 * by the lever rule; inside, it is the full gradient of the band's energy.
 * With forces it also adds the pair's virial f_a D_b to virial[3a+b] (f the
 * conservative force on rod i, D = R_i - R_j the minimum image).
 */
DEVICE geom pairForce(int i, int j, bool addForces, mixed* virial, GLOBAL const mixed4* RESTRICT rodOrigin, GLOBAL const mixed4* RESTRICT rodOffset,
        GLOBAL const geom4* RESTRICT rodAxis,
#ifndef SINGLE_DIAMETER
        GLOBAL const geom* RESTRICT rodDiameter,
#endif
#ifdef USE_DAMPING
        GLOBAL const mixed4* RESTRICT velm,
#endif
        GLOBAL const int4* RESTRICT rodSources, GLOBAL const geom4* RESTRICT rodWeights,
        GLOBAL mm_ulong* RESTRICT forceBuffer LOW_ARG, BOX_ARGS) {
    // R_i - R_j from the origins' difference (exact for nearby origins) and the small centre offsets.
    mixed4 oi = rodOrigin[i], oj = rodOrigin[j], fi = rodOffset[i], fj = rodOffset[j];
    geom4 ai = rodAxis[i], aj = rodAxis[j];
    mixed3 dm = minimumImage(make_mixed3((oi.x-oj.x)+(fi.x-fj.x), (oi.y-oj.y)+(fi.y-fj.y), (oi.z-oj.z)+(fi.z-fj.z)),
                             boxSize, invBoxSize, boxVecX, boxVecY, boxVecZ);
    geom3 D = make_geom3((geom) dm.x, (geom) dm.y, (geom) dm.z);
    geom hi = ai.w, hj = aj.w;
    geom contactDistance = CONTACT_DISTANCE(i, j);
    geom reach = hi+hj+contactDistance;
    if (dot(D, D) >= reach*reach)
        return 0;
    geom3 ui = make_geom3(ai.x, ai.y, ai.z), uj = make_geom3(aj.x, aj.y, aj.z);
    geom b = dot(ui, uj), c = dot(ui, D), e = dot(uj, D);
    geom sin2 = sine2(ui, uj, b);
    geom s, t;
    closestPoint(b, c, e, hi, hj, sin2, &s, &t);
#ifdef USE_BAND
    bool inBand = (hi > 0 && hj > 0 && sin2 < (geom) SIN2_THRESHOLD);
    Dual5 sDual, tDual;
    if (inBand) {
        bandLocation(b, c, e, hi, hj, sin2, &sDual, &tDual);
        s = sDual.v;
        t = tDual.v;
    }
#else
    bool inBand = false;
#endif
    geom3 r = D+ui*s-uj*t;
    geom distance = sqrt(dot(r, r));
    if (distance >= contactDistance)
        return 0;
    geom overlap = contactDistance-distance;
    if (!addForces)
        return 0.5f*(geom) SPRING_CONSTANT*overlap*overlap;
    geom weightI = (hi > 0 ? 0.5f+0.5f*s/hi : 0.5f);
    geom weightJ = (hj > 0 ? 0.5f+0.5f*t/hj : 0.5f);
    geom3 normal = (distance > 0 ? r*(1/distance) : crossingNormal(ui, uj));
    geom3 fp[4];  // forces on p_i, q_i, p_j, q_j
    if (!inBand || distance == 0) {
        geom3 f = normal*((geom) SPRING_CONSTANT*overlap);
        fp[0] = f*(1-weightI);
        fp[1] = f*weightI;
        fp[2] = -f*(1-weightJ);
        fp[3] = -f*weightJ;
    }
#ifdef USE_BAND
    else {
        // E = (k/2) delta^2 with r = D + s u_i - t u_j and (s, t) functions of y = (b, c, e, h_i, h_j).
        // g = dE/dr; dE/dx = g.dr/dx at fixed (s, t) + sum_y A_y dy/dx, A_y = (g.u_i) ds/dy - (g.u_j) dt/dy.
        geom3 g = normal*(-(geom) SPRING_CONSTANT*overlap);
        geom alpha = dot(g, ui), beta = dot(g, uj);
        geom A[5];
        for (int k = 0; k < 5; k++)
            A[k] = alpha*sDual.d[k]-beta*tDual.d[k];
        geom3 vi = project(ui, g*s+uj*A[0]+D*A[1])*(1/(2*hi));
        geom3 vj = project(uj, g*(-t)+ui*A[0]+D*A[2])*(1/(2*hj));
        geom3 shift = ui*(0.5f*A[1])+uj*(0.5f*A[2]);
        geom3 gHalf = g*0.5f;
        fp[0] = -(gHalf-vi+shift-ui*(0.5f*A[3]));
        fp[1] = -(gHalf+vi+shift+ui*(0.5f*A[3]));
        fp[2] = -(-gHalf-vj-shift-uj*(0.5f*A[4]));
        fp[3] = -(-gHalf+vj-shift+uj*(0.5f*A[4]));
    }
#endif
    addPairVirial(virial, fp[0]+fp[1], D);
#ifdef USE_DAMPING
    {
        // rodSources[rod] = (end1 particle 1, end1 particle 2, end2 particle 1, end2 particle 2).
        int4 ai4 = rodSources[i], bi4 = rodSources[j];
        geom4 wi = rodWeights[i], wj = rodWeights[j];
        geom3 vp = capVelocity(velm, ai4.x, ai4.y, wi.x, wi.y), vq = capVelocity(velm, ai4.z, ai4.w, wi.z, wi.w);
        geom3 vpj = capVelocity(velm, bi4.x, bi4.y, wj.x, wj.y), vqj = capVelocity(velm, bi4.z, bi4.w, wj.z, wj.w);
        geom3 vI = vp*(1-weightI)+vq*weightI, vJ = vpj*(1-weightJ)+vqj*weightJ;
        geom3 f = normal*(-(geom) DAMPING*dot(vI-vJ, normal));
        fp[0] += f*(1-weightI);
        fp[1] += f*weightI;
        fp[2] -= f*(1-weightJ);
        fp[3] -= f*weightJ;
    }
#endif
    addRodForces(forceBuffer LOW_PASS, rodSources[i], rodWeights[i], fp[0], fp[1]);
    addRodForces(forceBuffer LOW_PASS, rodSources[j], rodWeights[j], fp[2], fp[3]);
    return 0.5f*(geom) SPRING_CONSTANT*overlap*overlap;
}

#ifdef SINGLE_DIAMETER
#define DIAMETER_ARG
#define DIAMETER_PASS
#else
#define DIAMETER_ARG GLOBAL const geom* RESTRICT rodDiameter,
#define DIAMETER_PASS rodDiameter,
#endif
#ifdef USE_DAMPING
#define DAMPING_ARG GLOBAL const mixed4* RESTRICT velm,
#define DAMPING_PASS velm,
#else
#define DAMPING_ARG
#define DAMPING_PASS
#endif
#define PAIR_ARGS GLOBAL const int2* RESTRICT pairs, GLOBAL const int* RESTRICT flags, int maxPairs, \
        GLOBAL const mixed4* RESTRICT rodOrigin, GLOBAL const mixed4* RESTRICT rodOffset, GLOBAL const geom4* RESTRICT rodAxis, \
        DIAMETER_ARG DAMPING_ARG GLOBAL const int4* RESTRICT rodSources, GLOBAL const geom4* RESTRICT rodWeights, \
        GLOBAL mm_ulong* RESTRICT forceBuffer LOW_ARG, GLOBAL mixed* RESTRICT energyBuffer, \
        GLOBAL mixed* RESTRICT virialBuffer, BOX_ARGS
#define PAIR_PASS rodOrigin, rodOffset, rodAxis, DIAMETER_PASS DAMPING_PASS rodSources, rodWeights, forceBuffer LOW_PASS, \
        boxSize, invBoxSize, boxVecX, boxVecY, boxVecZ

/** Forces and the virial of every listed pair; the energy is not accumulated. */
KERNEL void computeForces(PAIR_ARGS) {
    int numPairs = min(flags[FLAG_PAIR_COUNT], maxPairs);
    mixed virial[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};
    for (int index = GLOBAL_ID; index < numPairs; index += GLOBAL_SIZE) {
        int2 pair = pairs[index];
        pairForce(pair.x, pair.y, true, virial, PAIR_PASS);
    }
    storeVirial(virialBuffer, virial);
}

/** Forces, virial and energy of every listed pair. */
KERNEL void computeForcesAndEnergy(PAIR_ARGS) {
    int numPairs = min(flags[FLAG_PAIR_COUNT], maxPairs);
    mixed energy = 0;
    mixed virial[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};
    for (int index = GLOBAL_ID; index < numPairs; index += GLOBAL_SIZE) {
        int2 pair = pairs[index];
        energy += pairForce(pair.x, pair.y, true, virial, PAIR_PASS);
    }
    energyBuffer[GLOBAL_ID] += energy;
    storeVirial(virialBuffer, virial);
}

/** The energy of every listed pair, no forces and no virial (includeForces = false). */
KERNEL void computeEnergy(PAIR_ARGS) {
    int numPairs = min(flags[FLAG_PAIR_COUNT], maxPairs);
    mixed energy = 0;
    mixed unused[9];
    for (int index = GLOBAL_ID; index < numPairs; index += GLOBAL_SIZE) {
        int2 pair = pairs[index];
        energy += pairForce(pair.x, pair.y, false, unused, PAIR_PASS);
    }
    energyBuffer[GLOBAL_ID] += energy;
}

#ifdef EXTENDED_FORCES
/** A particle's force from the two private words (units 2^-32 and 2^-64), which are cleared. */
DEVICE mixed3 takeForce(GLOBAL mm_ulong* RESTRICT high, GLOBAL mm_ulong* RESTRICT low, int atom) {
    const mixed scaleHigh = 1/(mixed) 0x100000000, scaleLow = scaleHigh*scaleHigh;
    mixed f[3];
    for (int k = 0; k < 3; k++) {
        int index = atom+k*PADDED_NUM_ATOMS;
        f[k] = (mixed) ((mm_long) high[index])*scaleHigh + (mixed) ((mm_long) low[index])*scaleLow;
        high[index] = 0;
        low[index] = 0;
    }
    return make_mixed3(f[0], f[1], f[2]);
}

/** Add a force, rounded once to 2^-32, to OpenMM's buffer (one force group per particle: no atomics needed). */
DEVICE void putForce(GLOBAL mm_ulong* RESTRICT forceBuffer, int atom, mixed3 f) {
    forceBuffer[atom] += (mm_ulong) ((mm_long) rint(f.x*(mixed) 0x100000000));
    forceBuffer[atom+PADDED_NUM_ATOMS] += (mm_ulong) ((mm_long) rint(f.y*(mixed) 0x100000000));
    forceBuffer[atom+2*PADDED_NUM_ATOMS] += (mm_ulong) ((mm_long) rint(f.z*(mixed) 0x100000000));
}

/**
 * Hand the kernel's forces to OpenMM, each particle's sum rounded once.
 * forceGroups[g] = (a, b, constrained, 0): the two particles both caps of a
 * rod come from (b = -1 for a particle on its own). With REMOVE_AXIAL and a
 * constraint between a and b, the part of the relative force along the bond,
 * which the constraint cancels, is removed: f_a + f_b and the torque stay,
 * and the particle forces are then of the size of the rod's residual.
 */
KERNEL void finishForces(GLOBAL mm_ulong* RESTRICT forceBuffer, GLOBAL mm_ulong* RESTRICT high, GLOBAL mm_ulong* RESTRICT low,
        GLOBAL const int4* RESTRICT forceGroups, GLOBAL const real4* RESTRICT posq, GLOBAL const real4* RESTRICT posqCorrection) {
    for (int g = GLOBAL_ID; g < NUM_FORCE_GROUPS; g += GLOBAL_SIZE) {
        int4 group = forceGroups[g];
        mixed3 fa = takeForce(high, low, group.x);
        if (group.y >= 0) {
            mixed3 fb = takeForce(high, low, group.y);
#ifdef REMOVE_AXIAL
            if (group.z != 0) {
                mixed3 d = loadPosition(posq, posqCorrection, group.y)-loadPosition(posq, posqCorrection, group.x);
                mixed d2 = dot(d, d);
                if (d2 > 0) {
                    mixed3 u = d*(1/sqrt(d2));
                    mixed tension = 0.5f*dot(fa-fb, u);
                    fa -= u*tension;
                    fb += u*tension;
                }
            }
#endif
            putForce(forceBuffer, group.y, fb);
        }
        putForce(forceBuffer, group.x, fa);
    }
}
#endif
