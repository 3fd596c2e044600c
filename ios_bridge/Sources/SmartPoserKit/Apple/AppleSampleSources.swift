// The Apple sources as tracker inputs. Each is built where its adapter is (see the adapters' guards).

#if (canImport(CoreMotion) && (os(iOS) || os(watchOS))) || !canImport(Darwin)
extension SampleSource {
    /// The phone's Core Motion (`motion.samples`): phone samples, tagged with the tracker's phase.
    public static func phone(_ motion: MotionSource) -> SampleSource {
        mapping(name: "phone motion", { motion.samples }, SampleInput.phone)
    }
}
#endif

#if (canImport(WatchConnectivity) && (os(iOS) || os(watchOS))) || !canImport(Darwin)
extension SampleSource {
    /// The watch's samples as the watch link delivers them (`receiver.samples`: late, in batches), tagged
    /// with the tracker's phase when they arrive.
    public static func watch(_ receiver: WatchLinkReceiver) -> SampleSource {
        mapping(name: "watch link", { receiver.samples }, SampleInput.watch)
    }
}
#endif

#if (canImport(NearbyInteraction) && (os(iOS) || os(watchOS))) || !canImport(Darwin)
extension SampleSource {
    /// Nearby Interaction's distances (`uwb.samples`).
    public static func uwb(_ uwb: UWBSource) -> SampleSource {
        mapping(name: "uwb", { uwb.samples }, SampleInput.uwb)
    }
}
#endif
