#version 450
// Writes the two targets the depth cameras read: Position (camera-frame xyz, and the depth-buffer value in w, < 1
// where geometry was hit, as in SAPIEN's default pack) and Segmentation (mesh id, entity id). No lighting, no colour
// target: the point clouds need neither. Fragments of fully transparent texels are dropped as the default pass drops
// them, so the same pixels are hit.

layout(set = 2, binding = 0) uniform MaterialBuffer {
  vec4 emission;
  vec4 baseColor;
  float fresnel;
  float roughness;
  float metallic;
  float transmission;
  float ior;
  float transmissionRoughness;
  int textureMask;
  int padding1;
  vec4 textureTransforms[6];
} materialBuffer;

layout(set = 2, binding = 1) uniform sampler2D colorTexture;
// Unused here, declared because SAPIEN binds every material texture by name.
layout(set = 2, binding = 2) uniform sampler2D roughnessTexture;
layout(set = 2, binding = 3) uniform sampler2D normalTexture;
layout(set = 2, binding = 4) uniform sampler2D metallicTexture;
layout(set = 2, binding = 5) uniform sampler2D emissionTexture;

// The scene set is part of the interface SAPIEN expects of a pass; lights do not matter to positions.
struct PointLight {
  vec4 position;
  vec4 emission;
};
struct DirectionalLight {
  vec4 direction;
  vec4 emission;
};
struct SpotLight {
  vec4 position;
  vec4 direction;
  vec4 emission;
};
layout(set = 3, binding = 0) uniform SceneBuffer {
  vec4 ambientLight;
  DirectionalLight directionalLights[3];
  SpotLight spotLights[10];
  PointLight pointLights[10];
  SpotLight texturedLights[1];
} sceneBuffer;

layout(location = 0) in vec4 inCameraPosition;
layout(location = 1) in vec2 inUV;
layout(location = 2) in flat uvec4 inIds;

layout(location = 0) out vec4 outPosition;
layout(location = 1) out uvec4 outSegmentation;

void main() {
  float alpha = materialBuffer.baseColor.a;
  if ((materialBuffer.textureMask & 1) != 0) {
    alpha = texture(colorTexture, inUV * materialBuffer.textureTransforms[0].zw + materialBuffer.textureTransforms[0].xy).a;
  }
  if (alpha == 0) {
    discard;
  }
  outPosition = vec4(inCameraPosition.xyz, 1.0);
  outSegmentation = inIds;
}
