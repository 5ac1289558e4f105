// The materials of this shader batched (render --binding batched): one std140 array of
// records in the material group's buffer, as many as one uniform binding holds. The
// actor's record names its material's, and `material.NAME` in method code is rewritten
// to read that record's member in place. Where the target's compiler refuses bool or
// two-row matrices in uniform blocks (naga, also in any struct), the record stores those
// as uint and vec4 columns, which wgshlb_loadMaterial(index) rebuilds into the private
// globals below.
struct wgshlb_Material {
//@insert block_members
};

$material_layout uniform MaterialBlock {
    wgshlb_Material records[$material_records];
} wgshlb_materials;

//@insert converted_globals

// The index is a stage input, declared after the material: main passes it.
void wgshlb_loadMaterial(uint index) {
//@insert loads
}
