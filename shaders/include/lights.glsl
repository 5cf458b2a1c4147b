// Area lights (quads first, then spheres) in one storage buffer, picked by power.
// Layout per light (4 vec4): quad: (corner, area), (edge_u, 0), (edge_v, 0),
// (radiance, cdf); sphere: (center, radius), 0, 0, (radiance, cdf).
struct AreaLight { vec4 a; vec4 b; vec4 c; vec4 radiance_cdf; };
layout(std430, binding = LIGHTS_BINDING) readonly buffer AreaLights { AreaLight area_lights[]; };

// The light that u in [0, 1) picks by power, and the probability of picking it.
int pick_area_light(float u, out float pick) {
    int index = 0;
    float cdf_below = 0.0;
    while (index < NUM_AREA_LIGHTS - 1 && u >= area_lights[index].radiance_cdf.w) {
        cdf_below = area_lights[index].radiance_cdf.w;
        ++index;
    }
    pick = area_lights[index].radiance_cdf.w - cdf_below;
    return index;
}

// One light sample seen from p: direction, distance to the emitter, and radiance / pdf
// (solid-angle pdf times the probability of picking this light). false: no contribution.
bool sample_area_light(vec3 p, vec3 u, out vec3 dir, out float dist, out vec3 value) {
    float pick;
    int index = pick_area_light(u.x, pick);
    AreaLight light = area_lights[index];
    if (index < NUM_QUAD_LIGHTS) {
        vec3 q = light.a.xyz + u.y * light.b.xyz + u.z * light.c.xyz;
        vec3 to_light = q - p;
        float dist2 = dot(to_light, to_light);
        dist = sqrt(dist2);
        dir = to_light / dist;
        vec3 light_normal = normalize(cross(light.b.xyz, light.c.xyz));
        float cos_light = -dot(dir, light_normal);  // one-sided emitter
        if (cos_light <= 0.0 || dist2 <= 0.0) return false;
        value = light.radiance_cdf.rgb * (light.a.w * cos_light / (dist2 * pick));
        return true;
    }
    // Sphere: uniform over the cone it subtends.
    vec3 to_center = light.a.xyz - p;
    float d2 = dot(to_center, to_center);
    float r = light.a.w;
    if (d2 <= r * r) return false;  // inside the light: no direction to sample
    float d = sqrt(d2);
    float cos_max = sqrt(max(1.0 - r * r / d2, 0.0));
    dir = sample_cone(to_center / d, cos_max, u.yz);
    // Distance to the near intersection with the sphere along dir.
    float b = dot(dir, to_center);
    dist = b - sqrt(max(b * b - d2 + r * r, 0.0));
    value = light.radiance_cdf.rgb * (2.0 * PI * (1.0 - cos_max) / pick);
    return true;
}
