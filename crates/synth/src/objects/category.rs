//! The object categories: parametric shapes with realistic sizes, colours and semantic attributes.

use std::f64::consts::FRAC_PI_2;

use mmgrasp_geometry::Vector3;
use rand::Rng;
use serde::{Deserialize, Serialize};

use super::object::{Object, Part};
use super::shape::Shape;

/// Which GraspNet-style split an object belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ObjectSplit {
    /// Training categories and parameter ranges.
    Seen,
    /// Training categories, parameters outside the training ranges.
    Similar,
    /// Categories never used in training.
    Unknown,
}

/// Coarse shape word for instructions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ShapeWord {
    /// Balls, fruit, cans seen from above.
    Round,
    /// Markers, bananas, hammers.
    Long,
    /// Plates.
    Flat,
    /// Boxes and blocks.
    Boxy,
}

/// What an object is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Affordance {
    /// Food.
    Eat,
    /// Drinks and drinking vessels.
    Drink,
    /// Toys.
    Play,
    /// Containers.
    HoldOtherThings,
    /// Tools.
    Tool,
}

/// Named colours of the palette, with their RGB.
pub const PALETTE: [(&str, [u8; 3]); 11] = [
    ("red", [200, 30, 35]),
    ("green", [40, 160, 60]),
    ("blue", [35, 80, 200]),
    ("yellow", [235, 205, 40]),
    ("orange", [240, 130, 20]),
    ("purple", [130, 50, 160]),
    ("white", [235, 235, 230]),
    ("black", [30, 30, 32]),
    ("brown", [120, 75, 40]),
    ("pink", [240, 130, 170]),
    ("grey", [128, 128, 128]),
];

/// The categories. Seen and Similar objects come from the first twelve; the last five are Unknown.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Category {
    Box,
    Can,
    Bottle,
    Mug,
    Cup,
    Bowl,
    Ball,
    Apple,
    Lemon,
    Marker,
    Block,
    Plate,
    Banana,
    Hammer,
    Drill,
    Donut,
    SprayBottle,
    /// A mesh loaded from a file (always Unknown).
    Other,
}

impl Category {
    /// Categories of the Seen and Similar splits (training categories).
    pub const TRAINING: [Category; 12] = [
        Category::Box,
        Category::Can,
        Category::Bottle,
        Category::Mug,
        Category::Cup,
        Category::Bowl,
        Category::Ball,
        Category::Apple,
        Category::Lemon,
        Category::Marker,
        Category::Block,
        Category::Plate,
    ];
    /// Every category an instruction can name: the training ones, then the Unknown split's.
    pub const ALL_NAMED: [Category; 17] = {
        let mut all = [Category::Other; 17];
        let mut i = 0;
        while i < Self::TRAINING.len() {
            all[i] = Self::TRAINING[i];
            i += 1;
        }
        while i < all.len() {
            all[i] = Self::UNKNOWN[i - Self::TRAINING.len()];
            i += 1;
        }
        all
    };
    /// Categories only in the Unknown split.
    pub const UNKNOWN: [Category; 5] = [
        Category::Banana,
        Category::Hammer,
        Category::Drill,
        Category::Donut,
        Category::SprayBottle,
    ];

    /// The label used in instructions.
    pub fn label(self) -> &'static str {
        match self {
            Category::Box => "box",
            Category::Can => "can",
            Category::Bottle => "bottle",
            Category::Mug => "mug",
            Category::Cup => "cup",
            Category::Bowl => "bowl",
            Category::Ball => "ball",
            Category::Apple => "apple",
            Category::Lemon => "lemon",
            Category::Marker => "marker",
            Category::Block => "block",
            Category::Plate => "plate",
            Category::Banana => "banana",
            Category::Hammer => "hammer",
            Category::Drill => "drill",
            Category::Donut => "donut",
            Category::SprayBottle => "spray bottle",
            Category::Other => "object",
        }
    }

    /// Coarse shape word.
    pub fn shape_word(self) -> ShapeWord {
        use Category::*;
        match self {
            Box | Block | Drill => ShapeWord::Boxy,
            Can | Ball | Apple | Lemon | Donut | Bowl | Cup | Mug | Other => ShapeWord::Round,
            Bottle | Marker | Banana | Hammer | SprayBottle => ShapeWord::Long,
            Plate => ShapeWord::Flat,
        }
    }

    /// Affordances.
    pub fn affordances(self) -> &'static [Affordance] {
        use Affordance::*;
        use Category as C;
        match self {
            C::Apple | C::Lemon | C::Banana | C::Donut => &[Eat],
            C::Can | C::Bottle => &[Drink],
            C::Mug | C::Cup => &[Drink, HoldOtherThings],
            C::Bowl | C::Plate | C::Box => &[HoldOtherThings],
            C::Ball | C::Block => &[Play],
            C::Marker | C::Hammer | C::Drill | C::SprayBottle => &[Tool],
            C::Other => &[],
        }
    }

    /// Colours an instance may have.
    pub fn colours(self) -> &'static [&'static str] {
        use Category as C;
        match self {
            C::Apple => &["red", "green", "yellow"],
            C::Lemon => &["yellow"],
            C::Banana => &["yellow"],
            C::Donut => &["brown", "pink"],
            C::Plate | C::Bowl => &["white", "blue", "grey"],
            C::Drill => &["orange", "black", "green"],
            C::Hammer => &["black", "red", "grey"],
            _ => &[
                "red", "green", "blue", "yellow", "orange", "purple", "white", "black", "pink",
                "grey",
            ],
        }
    }

    /// Density, kg/m³.
    pub fn density(self) -> f64 {
        use Category as C;
        match self {
            C::Apple | C::Lemon | C::Banana => 800.0,
            C::Ball | C::Donut => 300.0,
            C::Box => 250.0,
            C::Hammer | C::Drill => 1200.0,
            _ => 600.0,
        }
    }

    /// Builds an instance (not for [`Category::Other`], which comes from a mesh file). `scale` multiplies every size and `aspect` stretches the main axis; the
    /// Seen split draws both in [0.9, 1.1], Similar outside it.
    pub fn build(self, scale: f64, aspect: f64, rng: &mut impl Rng) -> Object {
        let s = scale;
        let u =
            |rng: &mut dyn rand::RngCore, lo: f64, hi: f64| lo + (hi - lo) * rng.random::<f64>();
        use Category as C;
        let parts = match self {
            C::Box => {
                let half = Vector3::new(
                    u(rng, 0.025, 0.04),
                    u(rng, 0.018, 0.03),
                    u(rng, 0.03, 0.06) * aspect,
                ) * s;
                vec![Part::at_origin(Shape::Cuboid { half })]
            }
            C::Block => {
                let a = u(rng, 0.018, 0.025) * s;
                vec![Part::at_origin(Shape::Cuboid {
                    half: Vector3::new(a, a, a * aspect),
                })]
            }
            C::Can => vec![Part::at_origin(Shape::Cylinder {
                radius: u(rng, 0.028, 0.034) * s,
                half_height: u(rng, 0.05, 0.065) * s * aspect,
            })],
            C::Ball => vec![Part::at_origin(Shape::Sphere {
                radius: u(rng, 0.028, 0.038) * s,
            })],
            C::Lemon => {
                let r = u(rng, 0.024, 0.028) * s;
                vec![Part::at_origin(Shape::Ellipsoid {
                    radii: Vector3::new(r * 1.35 * aspect, r, r),
                })]
            }
            C::Apple => {
                let r = u(rng, 0.034, 0.042) * s;
                let h = r * 1.8 * aspect;
                let profile = vec![
                    [0.0, 0.0],
                    [0.55 * r, 0.02 * h],
                    [0.95 * r, 0.25 * h],
                    [r, 0.5 * h],
                    [0.85 * r, 0.85 * h],
                    [0.45 * r, h],
                    [0.0, 0.93 * h],
                ];
                vec![Part::at_origin(Shape::Lathe { profile })]
            }
            C::Bottle => {
                let r = u(rng, 0.028, 0.034) * s;
                let h = u(rng, 0.17, 0.21) * s * aspect;
                let neck = 0.35 * r;
                let profile = vec![
                    [0.0, 0.0],
                    [r, 0.0],
                    [r, 0.65 * h],
                    [neck, 0.85 * h],
                    [neck, h],
                    [0.0, h],
                ];
                vec![Part::at_origin(Shape::Lathe { profile })]
            }
            C::Cup | C::Mug => {
                let r = u(rng, 0.032, 0.04) * s;
                let h = u(rng, 0.08, 0.1) * s * aspect;
                let wall = 0.004;
                let taper = if self == C::Cup { 0.8 } else { 1.0 };
                let profile = vec![
                    [0.0, 0.0],
                    [taper * r, 0.0],
                    [r, h],
                    [r - wall, h],
                    [taper * r - wall, wall],
                    [0.0, wall],
                ];
                let mut parts = vec![Part::at_origin(Shape::Lathe { profile })];
                if self == C::Mug {
                    let handle = Shape::Torus {
                        major: 0.3 * h,
                        minor: 0.006,
                    };
                    parts.push(Part::placed(
                        handle,
                        Vector3::new(r, 0.0, 0.5 * h),
                        Vector3::new(FRAC_PI_2, 0.0, 0.0),
                    ));
                }
                parts
            }
            C::Bowl => {
                let r = u(rng, 0.06, 0.075) * s;
                let h = u(rng, 0.045, 0.06) * s * aspect;
                let wall = 0.005;
                let profile = vec![
                    [0.0, 0.0],
                    [0.5 * r, 0.0],
                    [0.9 * r, 0.5 * h],
                    [r, h],
                    [r - wall, h],
                    [0.9 * r - wall, 0.5 * h + wall],
                    [0.5 * r - wall, wall],
                    [0.0, wall],
                ];
                vec![Part::at_origin(Shape::Lathe { profile })]
            }
            C::Plate => {
                let r = u(rng, 0.08, 0.1) * s;
                let t = 0.012 * s;
                let profile = vec![
                    [0.0, 0.0],
                    [0.7 * r, 0.0],
                    [r, t * aspect],
                    [r - 0.004, t * aspect],
                    [0.7 * r - 0.002, 0.004],
                    [0.0, 0.004],
                ];
                vec![Part::at_origin(Shape::Lathe { profile })]
            }
            C::Marker => {
                let r = u(rng, 0.008, 0.01) * s;
                let l = u(rng, 0.06, 0.07) * s * aspect;
                vec![
                    Part::placed(
                        Shape::Cylinder {
                            radius: r,
                            half_height: l,
                        },
                        Vector3::zeros(),
                        Vector3::new(0.0, FRAC_PI_2, 0.0),
                    ),
                    Part::placed(
                        Shape::Cylinder {
                            radius: r * 1.15,
                            half_height: 0.015,
                        },
                        Vector3::new(l - 0.012, 0.0, 0.0),
                        Vector3::new(0.0, FRAC_PI_2, 0.0),
                    ),
                ]
            }
            C::Banana => {
                let r = u(rng, 0.016, 0.02) * s;
                let bend = u(rng, 0.08, 0.1) * s * aspect;
                (0..5)
                    .map(|i| {
                        let a = -0.6 + 0.3 * i as f64;
                        let c = Vector3::new(bend * a.sin(), 0.0, bend * (1.0 - a.cos()));
                        let radii = Vector3::new(0.035 * s * aspect, r, r);
                        Part::placed(Shape::Ellipsoid { radii }, c, Vector3::new(0.0, -a, 0.0))
                    })
                    .collect()
            }
            C::Hammer => {
                let l = u(rng, 0.13, 0.16) * s * aspect;
                let hr = u(rng, 0.011, 0.014) * s;
                vec![
                    Part::placed(
                        Shape::Cylinder {
                            radius: hr,
                            half_height: l / 2.0,
                        },
                        Vector3::zeros(),
                        Vector3::new(0.0, FRAC_PI_2, 0.0),
                    ),
                    Part::placed(
                        Shape::Cuboid {
                            half: Vector3::new(0.014 * s, 0.05 * s, 0.014 * s),
                        },
                        Vector3::new(l / 2.0, 0.0, 0.0),
                        Vector3::zeros(),
                    ),
                ]
            }
            C::Drill => {
                let body = u(rng, 0.08, 0.1) * s * aspect;
                vec![
                    Part::placed(
                        Shape::Cylinder {
                            radius: 0.028 * s,
                            half_height: body / 2.0,
                        },
                        Vector3::new(0.0, 0.0, 0.09 * s),
                        Vector3::new(0.0, FRAC_PI_2, 0.0),
                    ),
                    Part::placed(
                        Shape::Cuboid {
                            half: Vector3::new(0.018 * s, 0.016 * s, 0.055 * s),
                        },
                        Vector3::new(-0.015 * s, 0.0, 0.035 * s),
                        Vector3::zeros(),
                    ),
                    Part::placed(
                        Shape::Cylinder {
                            radius: 0.01 * s,
                            half_height: 0.02 * s,
                        },
                        Vector3::new(body / 2.0 + 0.02 * s, 0.0, 0.09 * s),
                        Vector3::new(0.0, FRAC_PI_2, 0.0),
                    ),
                ]
            }
            C::Donut => vec![Part::at_origin(Shape::Torus {
                major: u(rng, 0.03, 0.036) * s,
                minor: u(rng, 0.014, 0.018) * s * aspect,
            })],
            C::Other => {
                unreachable!("mesh objects are built from their file by ObjectInfo::object")
            }
            C::SprayBottle => {
                let r = u(rng, 0.03, 0.035) * s;
                let h = u(rng, 0.13, 0.16) * s * aspect;
                vec![
                    Part::placed(
                        Shape::Cylinder {
                            radius: r,
                            half_height: h / 2.0,
                        },
                        Vector3::zeros(),
                        Vector3::zeros(),
                    ),
                    Part::placed(
                        Shape::Cuboid {
                            half: Vector3::new(0.03 * s, 0.014 * s, 0.025 * s),
                        },
                        Vector3::new(0.008 * s, 0.0, h / 2.0 + 0.02 * s),
                        Vector3::zeros(),
                    ),
                ]
            }
        };
        Object::new(parts)
    }
}
