//! Particle state as flat per-property arrays (structure of arrays) with stable ids.
//!
//! Free grains and wall grains live in the same arrays so that one pair loop serves both;
//! wall grains have zero inverse mass and inertia and follow the prescribed motion of their wall.

/// What a particle is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Kind {
    /// A free grain, integrated in time.
    Free = 0,
    /// A grain embedded in the bottom wall (prescribed motion, infinite mass).
    WallBottom = 1,
    /// A grain embedded in the top wall (prescribed motion, infinite mass).
    WallTop = 2,
}

impl Kind {
    /// Decode from the integer used in arrays and files.
    pub fn from_u8(v: u8) -> Option<Kind> {
        match v {
            0 => Some(Kind::Free),
            1 => Some(Kind::WallBottom),
            2 => Some(Kind::WallTop),
            _ => None,
        }
    }
    /// Whether the particle belongs to a wall.
    #[inline]
    pub fn is_wall(self) -> bool {
        self != Kind::Free
    }
}

/// All per-particle data. Every array has length `len()`.
#[derive(Debug, Clone, Default)]
pub struct ParticleState {
    /// Stable identifier, unchanged by any reordering.
    pub id: Vec<u32>,
    /// Free or wall grain.
    pub kind: Vec<Kind>,
    /// Centre position (n, 3) \[m\].
    pub position: Vec<[f64; 3]>,
    /// Centre velocity (n, 3) [m/s].
    pub velocity: Vec<[f64; 3]>,
    /// Angular velocity (n, 3) [rad/s].
    pub omega: Vec<[f64; 3]>,
    /// Total force of the last evaluation (n, 3) \[N\].
    pub force: Vec<[f64; 3]>,
    /// Total torque of the last evaluation (n, 3) [N m].
    pub torque: Vec<[f64; 3]>,
    /// Constant external force applied every step (n, 3) \[N\]; zero unless set.
    pub external_force: Vec<[f64; 3]>,
    /// Radius (n,) \[m\].
    pub radius: Vec<f64>,
    /// Mass (n,) \[kg\]; for wall grains the nominal grain mass (they move as if infinitely heavy).
    pub mass: Vec<f64>,
    /// Inverse mass (n,) [1/kg]; zero for wall grains.
    pub inv_mass: Vec<f64>,
    /// Inverse moment of inertia (n,) [1/(kg m²)]; zero for wall grains.
    pub inv_inertia: Vec<f64>,
    /// Charge (n,) \[C\]; wall grains are neutral.
    pub charge: Vec<f64>,
}

impl ParticleState {
    /// Number of particles (free and wall).
    pub fn len(&self) -> usize {
        self.id.len()
    }
    /// Whether there are no particles.
    pub fn is_empty(&self) -> bool {
        self.id.is_empty()
    }
    /// Number of free grains.
    pub fn n_free(&self) -> usize {
        self.kind.iter().filter(|k| **k == Kind::Free).count()
    }
    /// Append one particle; `moment_factor` is I/(m R²) (2/5 for spheres, 1/2 for disks).
    #[allow(clippy::too_many_arguments)]
    pub fn push(&mut self, id: u32, kind: Kind, position: [f64; 3], velocity: [f64; 3], radius: f64, mass: f64, moment_factor: f64) {
        self.id.push(id);
        self.kind.push(kind);
        self.position.push(position);
        self.velocity.push(velocity);
        self.omega.push([0.0; 3]);
        self.force.push([0.0; 3]);
        self.torque.push([0.0; 3]);
        self.external_force.push([0.0; 3]);
        self.radius.push(radius);
        self.mass.push(mass);
        if kind.is_wall() {
            self.inv_mass.push(0.0);
            self.inv_inertia.push(0.0);
        } else {
            self.inv_mass.push(1.0 / mass);
            self.inv_inertia.push(1.0 / (moment_factor * mass * radius * radius));
        }
        self.charge.push(0.0);
    }

    /// Reorder the particles: particle k of the result is particle `order[k]` of `self`
    /// (`order` a permutation of 0..len(); panics otherwise). Ids go with their particles.
    pub fn permute(&mut self, order: &[u32]) {
        let n = self.len();
        assert_eq!(order.len(), n, "a permutation of {n} particles needs {n} indices");
        let mut seen = vec![false; n];
        for &o in order {
            let o = o as usize;
            assert!(o < n && !seen[o], "order is not a permutation of 0..{n}");
            seen[o] = true;
        }
        fn apply<T: Copy>(v: &mut Vec<T>, order: &[u32]) {
            *v = order.iter().map(|&o| v[o as usize]).collect();
        }
        // Every field named, so that a new per-particle array cannot be left out.
        let ParticleState { id, kind, position, velocity, omega, force, torque, external_force, radius, mass, inv_mass, inv_inertia, charge } = self;
        apply(id, order);
        apply(kind, order);
        for v in [position, velocity, omega, force, torque, external_force] {
            apply(v, order);
        }
        for v in [radius, mass, inv_mass, inv_inertia, charge] {
            apply(v, order);
        }
    }
}
