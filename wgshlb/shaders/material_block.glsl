// The material (its own group), one buffer per Material, read directly as `material`.
// Where the target's compiler refuses bool or two-row matrices in uniform blocks (naga,
// also in any struct), the block stores those as uint and vec4 columns; then
// wgshlb_loadMaterial() rebuilds them into the private globals below, and `material.NAME`
// in method code is rewritten to them.
$material_layout uniform MaterialBlock {
//@insert block_members
} material;

//@insert converted_globals

void wgshlb_loadMaterial() {
//@insert loads
}
