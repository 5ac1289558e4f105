// Interpolated from the vertex stage (positions and normals in view space).
$varyings_in

layout(location = $fragment_output_location) out vec4 fragColor;
