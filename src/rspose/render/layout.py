"""Column layout of the scene arrays shared by :mod:`.scene` and :mod:`.kernels`.

Primitives ``prims (n, 6) float64`` with ``ptype (n,)`` and ``pmat (n,)``:

* ``BOX``      x0, x1, y0, y1, z0, z1       (axis-aligned box)
* ``CYLINDER`` cx, cy, r, z0, z1, -         (vertical cylinder, no caps)
* ``SPHERE``   cx, cy, cz, r, -, -

Materials ``mats (m, N_MAT) float64``, columns below (lengths in metres,
texture scales in texels per metre). World frame: metric, z up, ground z = 0.
"""

BOX, CYLINDER, SPHERE = 0, 1, 2

# material kinds
K_FACADE, K_SURFACE, K_SIGN, K_CHECKER, K_FOLIAGE = 0, 1, 2, 3, 4

# material columns
KIND = 0
TEX_A, SCALE_A, OFF_AU, OFF_AV, SWAP_A = 1, 2, 3, 4, 5
TEX_B, SCALE_B, OFF_BU, OFF_BV, MIX_B = 6, 7, 8, 9, 10
NOISE_TEX, NOISE_SCALE, NOISE_AMP = 11, 12, 13
BRIGHT, CONTRAST = 14, 15
WIN_SX, WIN_SY, WIN_W, WIN_H, WIN_Z0, WIN_TEX, WIN_SCALE, WIN_BRIGHT, FRAME_W, WIN_U0, WIN_TOP = range(16, 27)
CHECK_SIZE, CHECK_U0, CHECK_V0, CHECK_NU, CHECK_NV = range(27, 32)
N_MAT = 32

# ground parameter vector
G_ENABLED, G_ROAD_HALF, G_WALK, G_ASPH_TEX, G_ASPH_SCALE, G_WALK_TEX, G_WALK_SCALE = range(7)
G_NOISE_TEX, G_NOISE_SCALE, G_NOISE_AMP, G_DASH, G_GAP, G_LINE_HALF, G_ZEBRA = range(7, 14)
G_ASPH_BRIGHT, G_WALK_BRIGHT = 14, 15
G_ASPH_CONTRAST, G_WALK_CONTRAST, G_ROT = 16, 17, 18  # texture contrast; texture-coordinate rotation (rad)
G_TEX2, G_TEX2_SCALE, G_TEX2_MIX = 19, 20, 21  # second photo modulating asphalt and sidewalk
N_GROUND = 22

SKY = -2
GROUND = -1
T_FAR = 400.0
