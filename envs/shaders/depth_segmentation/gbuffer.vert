#version 450
// Geometry pass of the depth cameras (envs/cameras.py, docs/design.md "Cameras"): camera-frame positions and
// segmentation ids only. The position is computed exactly as SAPIEN's default pass computes its PositionRaw target
// (view * model first, then the vertex), so the fused clouds are bit for bit those of the default shader pack.

layout(set = 0, binding = 0) uniform CameraBuffer {
  mat4 viewMatrix;
  mat4 projectionMatrix;
  mat4 viewMatrixInverse;
  mat4 projectionMatrixInverse;
  float width;
  float height;
} cameraBuffer;

layout(set = 1, binding = 0) uniform ObjectTransformBuffer {
  mat4 modelMatrix;
} objectTransformBuffer;

layout(set = 1, binding = 1) uniform ObjectDataBuffer {
  uvec4 segmentation;
  float transparency;
  int shadeFlat;
} objectDataBuffer;

layout(location = 0) in vec3 position;
layout(location = 1) in vec3 normal;
layout(location = 2) in vec2 uv;
layout(location = 3) in vec3 tangent;
layout(location = 4) in vec3 bitangent;

layout(location = 0) out vec4 outCameraPosition;
layout(location = 1) out vec2 outUV;
layout(location = 2) out flat uvec4 outIds;

void main() {
  mat4 modelView = cameraBuffer.viewMatrix * objectTransformBuffer.modelMatrix;
  outCameraPosition = modelView * vec4(position, 1);
  outUV = uv;
  outIds = objectDataBuffer.segmentation;
  gl_Position = cameraBuffer.projectionMatrix * outCameraPosition;
}
