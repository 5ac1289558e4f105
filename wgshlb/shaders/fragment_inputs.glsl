// Interpolated from the vertex stage, in view space.
layout(location = 0) in vec3 gPosition;
layout(location = 1) in vec3 gNormal;
layout(location = 2) in vec4 gColor;

layout(location = 0) out vec4 fragColor;
