//! What the exported files are: the maps an export writes and `<stem>_materials.json`, which
//! describes the object's materials and that layout for other tools.

use serde::{Deserialize, Serialize};

use crate::brdf::Lafortune;
use crate::objects::BuiltinObject;

/// Material index written where no chart is.
pub const NO_MATERIAL: f32 = -1.0;

/// `<stem>_materials.json`: the object's materials and how its files are laid out.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MaterialsFile {
    pub object: String,
    /// File name of the mesh, beside this file.
    pub mesh: String,
    pub units: String,
    pub texture_size: u32,
    /// How a texel maps to texture coordinates.
    pub uv_convention: String,
    /// Lobes per channel in the maps: `<stem>_lobe<k>_{cxy,cz,n}.exr` for k in 0..lobes.
    pub lobes: usize,
    pub maps: Vec<MapFile>,
    pub materials: Vec<MaterialEntry>,
}

/// One EXR map and what its channels hold.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapFile {
    pub file: String,
    pub quantity: String,
    /// Meaning of the R, G and B channels.
    pub channels: [String; 3],
    /// Value of texels outside every chart.
    pub empty: [f32; 3],
}

/// One material of the object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MaterialEntry {
    pub index: usize,
    pub name: String,
    /// Diffuse BRDF value (albedo/π) of red, green, blue.
    pub rho_d: [f64; 3],
    /// The lobes of the red, green and blue channel.
    pub lobes: [Vec<LobeEntry>; 3],
}

/// A Lafortune lobe `max(0, cxy (lx vx + ly vy) + cz lz vz)^n`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LobeEntry {
    pub cxy: f64,
    pub cz: f64,
    pub n: f64,
}

/// A parameter of a Lafortune lobe, as named in the map files.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum LobeParam {
    Cxy,
    Cz,
    N,
}

/// What one map holds, three channels per texel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum MapKind {
    RhoD,
    /// One parameter of lobe `lobe`, of red, green and blue.
    Lobe {
        lobe: usize,
        param: LobeParam,
    },
    Normal,
    Material,
}

impl LobeParam {
    pub(crate) const ALL: [LobeParam; 3] = [LobeParam::Cxy, LobeParam::Cz, LobeParam::N];

    fn name(self) -> &'static str {
        match self {
            LobeParam::Cxy => "cxy",
            LobeParam::Cz => "cz",
            LobeParam::N => "n",
        }
    }
}

impl MapKind {
    /// Every map of an object with `lobes` lobes per channel, in the order they are written.
    pub(crate) fn all(lobes: usize) -> Vec<MapKind> {
        let lobe_maps =
            (0..lobes).flat_map(|lobe| LobeParam::ALL.map(|param| MapKind::Lobe { lobe, param }));
        std::iter::once(MapKind::RhoD)
            .chain(lobe_maps)
            .chain([MapKind::Normal, MapKind::Material])
            .collect()
    }

    /// The map's file name for an export named `stem`.
    pub(crate) fn file_name(self, stem: &str) -> String {
        match self {
            MapKind::RhoD => format!("{stem}_rho_d.exr"),
            MapKind::Lobe { lobe, param } => format!("{stem}_lobe{lobe}_{}.exr", param.name()),
            MapKind::Normal => format!("{stem}_normal.exr"),
            MapKind::Material => format!("{stem}_material.exr"),
        }
    }

    /// Value of texels outside every chart.
    pub(crate) fn empty(self) -> [f32; 3] {
        match self {
            MapKind::Material => [NO_MATERIAL; 3],
            _ => [0.0; 3],
        }
    }

    fn describe(self, stem: &str) -> MapFile {
        let rgb = ["red", "green", "blue"];
        let (quantity, channels) = match self {
            MapKind::RhoD => (
                "diffuse BRDF value rho_d = albedo / pi (1/sr)".to_string(),
                rgb,
            ),
            MapKind::Lobe { lobe, param } => (
                format!(
                    "{} of Lafortune lobe {lobe} of each channel (0 0 0 where a channel has \
                     fewer lobes: such a lobe adds nothing)",
                    param.name()
                ),
                rgb,
            ),
            MapKind::Normal => (
                "true unit normal in object coordinates".to_string(),
                ["x", "y", "z"],
            ),
            MapKind::Material => ("material index into materials".to_string(), ["index"; 3]),
        };
        MapFile {
            file: self.file_name(stem),
            quantity,
            channels: channels.map(str::to_string),
            empty: self.empty(),
        }
    }
}

/// Most lobes any channel of any material of the object has.
pub(crate) fn lobe_count(object: &BuiltinObject) -> usize {
    object
        .materials
        .iter()
        .flat_map(|(_, brdf)| brdf.channels.iter().map(|c| c.lobes.len()))
        .max()
        .unwrap_or(0)
}

/// The description written to `<stem>_materials.json`.
pub(crate) fn describe(
    object: &BuiltinObject,
    mesh_name: &str,
    stem: &str,
    texture_size: u32,
    maps: &[MapKind],
) -> MaterialsFile {
    MaterialsFile {
        object: object.name.to_string(),
        mesh: mesh_name.to_string(),
        units: "metres, object coordinates, z up, resting on z = 0".to_string(),
        texture_size,
        uv_convention: "texel (x, y), row y from the top, is centred at u = (x + 0.5) / size, \
                        v = 1 - (y + 0.5) / size"
            .to_string(),
        lobes: lobe_count(object),
        maps: maps.iter().map(|kind| kind.describe(stem)).collect(),
        materials: object
            .materials
            .iter()
            .enumerate()
            .map(|(index, (name, brdf))| material_entry(index, name, brdf))
            .collect(),
    }
}

fn material_entry(index: usize, name: &str, brdf: &Lafortune) -> MaterialEntry {
    MaterialEntry {
        index,
        name: name.to_string(),
        rho_d: brdf.rho_d(),
        lobes: brdf.channels.each_ref().map(|c| {
            c.lobes
                .iter()
                .map(|l| LobeEntry {
                    cxy: l.cxy,
                    cz: l.cz,
                    n: l.n,
                })
                .collect()
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objects::builtin;

    #[test]
    fn maps_are_named_per_lobe_and_parameter() {
        let names: Vec<String> = MapKind::all(2).iter().map(|k| k.file_name("s")).collect();
        assert_eq!(
            names,
            [
                "s_rho_d.exr",
                "s_lobe0_cxy.exr",
                "s_lobe0_cz.exr",
                "s_lobe0_n.exr",
                "s_lobe1_cxy.exr",
                "s_lobe1_cz.exr",
                "s_lobe1_n.exr",
                "s_normal.exr",
                "s_material.exr",
            ]
        );
        assert_eq!(MapKind::all(0).len(), 3);
    }

    #[test]
    fn description_lists_every_map_and_material() {
        let object = builtin("figurine").expect("figurine");
        let maps = MapKind::all(lobe_count(&object));
        let file = describe(&object, "fig.ply", "fig", 64, &maps);
        assert_eq!(file.lobes, 1);
        assert_eq!(file.maps.len(), 6);
        assert_eq!(file.maps[2].file, "fig_lobe0_cz.exr");
        assert_eq!(
            file.maps[2].channels,
            ["red", "green", "blue"].map(String::from)
        );
        assert_eq!(file.maps[5].empty, [NO_MATERIAL; 3]);
        assert_eq!(file.materials.len(), object.materials.len());
        for (entry, (name, brdf)) in file.materials.iter().zip(&object.materials) {
            assert_eq!(&entry.name, name);
            for c in 0..3 {
                assert_eq!(entry.lobes[c][0].cxy, brdf.channels[c].lobes[0].cxy);
                assert_eq!(entry.lobes[c][0].n, brdf.channels[c].lobes[0].n);
            }
        }
    }
}
