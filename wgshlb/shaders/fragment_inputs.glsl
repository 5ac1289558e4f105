// Interpolated from the vertex stage, in view space.
$varyings_in

layout(location = $fragment_output_location) out vec4 fragColor;
