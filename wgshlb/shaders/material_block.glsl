// The material (group 1), one buffer per Material, read directly as `material`.
// naga refuses bool and two-row matrices in uniform blocks (and two-row matrices in any
// struct), so the block stores those as uint and vec4 columns; wgshlb_loadMaterial()
// rebuilds them into the private globals below, and `material.NAME` in method code
// is rewritten to them.
layout(set = 1, binding = 0) uniform MaterialBlock {
$block_members
} material;

$converted_globals

void wgshlb_loadMaterial() {
$loads
}
