/* Host stand-in for PX4's lib/mathlib/mathlib.h (math::constrain, min, max, radians). */
#pragma once

namespace math
{
template<typename T>
constexpr T constrain(T val, T min_val, T max_val)
{
	return (val < min_val) ? min_val : ((val > max_val) ? max_val : val);
}

template<typename T>
constexpr T min(T a, T b) { return (a < b) ? a : b; }

template<typename T>
constexpr T max(T a, T b) { return (a > b) ? a : b; }

template<typename T>
constexpr T radians(T degrees) { return degrees * (static_cast<T>(3.14159265358979323846) / static_cast<T>(180)); }
} // namespace math
