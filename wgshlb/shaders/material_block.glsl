// The material (group 1), one buffer per Material. naga refuses bool and two-row
// matrices in uniform blocks, so the block stores them as uint and vec4 columns and
// wgshlb_loadMaterial() rebuilds the values the method code sees in `material`.
layout(set = 1, binding = 0) uniform MaterialBlock {
$block_members
} materialBlock;

struct Material {
$struct_members
};

Material material;

void wgshlb_loadMaterial() {
$loads
}
