import Foundation

// The outlier rules of runtime_ref/calibration.py (`_inliers`, the median of numpy), internal.

/// The median of numpy: the mean of the two middle values for an even count.
func median(_ values: [Double]) -> Double {
    let s = values.sorted()
    let n = s.count
    return n % 2 == 1 ? s[n / 2] : (s[n / 2 - 1] + s[n / 2]) / 2
}

/// Which unit quaternions are within `limitDegrees` of their medoid (the one whose median angle to the
/// others is smallest; the first of equals, as numpy's argmin).
func medoidInliers(_ q: [Quaternion], limitDegrees: Double) -> [Bool] {
    let n = q.count
    var angle = [Double](repeating: 0, count: n * n)
    for i in 0..<n {
        for j in i..<n {
            let dot = abs(q[i].x * q[j].x + q[i].y * q[j].y + q[i].z * q[j].z + q[i].w * q[j].w)
            let a = 2 * acos(min(max(dot, 0), 1)) * 180 / .pi
            angle[i * n + j] = a
            angle[j * n + i] = a
        }
    }
    var medoid = 0
    var best = Double.infinity
    for i in 0..<n {
        let m = median(Array(angle[(i * n)..<((i + 1) * n)]))
        if m < best { best = m; medoid = i }
    }
    return (0..<n).map { angle[medoid * n + $0] <= limitDegrees }
}
